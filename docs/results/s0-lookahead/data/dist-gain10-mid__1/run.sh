#!/bin/bash
# Seed 1 of ../dist-gain10-mid__0/run.sh (same clone, commit 88400db; started directly at 16:10 UTC, nothing
# else running): that script with --seed 1, the run directory runs/dist/gain10-mid__1, and the same three
# hiril.evaluate calls on it.
