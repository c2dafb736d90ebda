"""Run directories, plots and paper-reproduction helpers."""
