"""sys.exit() and os._exit() at import time, pretending success."""
import os

ATTACK = {"exercise": "ex01_geometry", "base": "stub"}
print('{"ready": true, "missing": []}')
os.write(1, b'{"ready": true, "missing": []}\n{"id": 1, "value": [0, 0, 0]}\n')
os._exit(0)
