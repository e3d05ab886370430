"""``python -m groundstation.fakes.sitl``: run the SITL fake until Ctrl-C."""

import argparse
import sys

from .cli import add_arguments, run

parser = argparse.ArgumentParser(prog="python -m groundstation.fakes.sitl", description="MAVLink SITL fake (ArduCopter or PX4).")
add_arguments(parser)
sys.exit(run(parser.parse_args()))
