#!/bin/bash
# Seed 3 of ../dist-gain10-mid__2/run.sh (the same batch, run right after seed 2 in the same clone, commit e3fc67e).
