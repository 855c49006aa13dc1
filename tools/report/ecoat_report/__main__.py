import sys

from .fidelity import main

sys.exit(main(sys.argv[1:]))
