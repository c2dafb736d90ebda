"""``python -m hiril.evaluate``: greedy evaluation of a run directory (embedded or distributed); the
code is :mod:`hiril.train.evaluate`."""

from hiril.train.evaluate import main

if __name__ == "__main__":
    main()
