#!/bin/bash
# Seed 1 of ../dist-off__0/run.sh (the same batch, run right after seed 0 in the same clone, commit e3fc67e).
