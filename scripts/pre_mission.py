#!/usr/bin/env python3
"""Prepare a mission (same as ``auvsampler premission``): grid, land mask, prior and truth."""

import sys

from auvsampler.commands.premission import main

if __name__ == "__main__":
    sys.exit(main())
