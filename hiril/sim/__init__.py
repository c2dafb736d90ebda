"""The simulator worker service (`python -m hiril.sim`): one libsumo DriveEnv on the bus.
"""
