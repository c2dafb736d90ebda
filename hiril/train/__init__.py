"""The embedded runtime (`python -m hiril.train`): the trainer loop, its config, evaluation
(`python -m hiril.evaluate`) and the run directory both runtimes write.
"""
