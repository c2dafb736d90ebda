"""The simulated operator station service (`python -m hiril.station`, also `python -m hiril.operator`):
a simulated human (hiril.operators) driving a leased worker through the station protocol.
"""
