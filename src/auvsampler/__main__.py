import sys

from auvsampler.cli import main

sys.exit(main())
