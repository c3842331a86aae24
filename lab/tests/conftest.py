"""The lab's modules are scripts beside these tests, not part of the package: put lab/ on the path."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
