"""The whole distributed stack as local processes (`python -m hiril.up`): the stack and process control.
"""
