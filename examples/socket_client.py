"""Print GlintMarkers results live. Start: glint-markers run camera:0 --library paper-3x3 --socket 8766"""

import json
import socket
import sys

port = int(sys.argv[1]) if len(sys.argv) > 1 else 8766
with socket.create_connection(("127.0.0.1", port)) as connection:
    for line in connection.makefile(encoding="utf-8"):  # one JSON object per frame
        frame = json.loads(line)
        seen = ", ".join(f"{m['id']} ({m['distance_m'] or '?'} m)" for m in frame["markers"]) or "none"
        print(f"t={frame['t']:.3f} gazed={frame['gazed_id_voted']} markers: {seen}", flush=True)
