"""Print what MCAP recordings hold: channels, schemas, rates, message and episode counts, complete or not.

    python tools/mcap_info.py outputs/collect/<date>/<time>/recordings/collect.mcap [more files or folders]
    python tools/mcap_info.py --json run.mcap          # machine-readable, one JSON object per file
    python tools/mcap_info.py --recover fixed.mcap killed.mcap   # rewrite a cut-off file whole

Exit status: 0 all files complete, 1 some only recoverable (data lost at the end or in a chunk), 2 unreadable.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings
from pathlib import Path

from tactrl.record import RecordingError, inspect_recording, recording_files, recover


def _fmt_rate(r: float | None) -> str:
    return "-" if r is None else (f"{r:.0f} Hz" if r >= 10 else f"{r:.2f} Hz")


def print_info(info: dict) -> None:
    ep = info["episodes"]
    print(f"{info['path']}  ({info['bytes'] / 1e6:.2f} MB)")
    status, lost = info["status"], info["lost"]
    if status != "complete":
        status += f": McapDataset reads {lost['steps_readable']} steps, drops {lost['steps']} " \
                  f"({lost['seconds']:.3g} s)" + (f", up to {lost['open_chunk_steps_max']} more steps " \
                  f"({lost['open_chunk_seconds_max']:.3g} s) were in the chunk open when the writer stopped"
                                                  if "open_chunk_steps_max" in lost else "") + \
                  f"; {info['bad_chunks']} bad chunk(s)" + ("" if info["summary_ok"] else "; summary damaged")
    print(f"  status:    {status}")
    lt = info["log_time_s"]
    span = "-" if lt[0] is None else f"{lt[0]:.3f} .. {lt[1]:.3f} s"
    print(f"  messages:  {info['messages']} in {info['chunks']} chunks, log time {span}")
    print(f"  episodes:  {ep['ended']} ended, {ep['cut']} cut off (begun {ep['begun']})")
    if info["metadata"]:
        print(f"  metadata:  {', '.join(info['metadata'])}")
    if info["attachments"]:
        print("  attached:  " + ", ".join(f"{a['name']} ({a['bytes']} B)" for a in info["attachments"]))
    rows = [("topic", "schema", "role", "dtype", "shape", "messages", "rate")]
    for c in info["channels"]:
        rows.append((c["topic"], c["schema"] + ("" if c["tactrl"] else " (foreign)"), c["role"], c["dtype"],
                     "x".join(map(str, c["shape"])) or "-", str(c["messages"]), _fmt_rate(c["rate_hz"])))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print("  " + "  ".join(v.ljust(w) if i < 5 else v.rjust(w) for i, (v, w) in enumerate(zip(r, widths))))
    for line in info["loss"]:
        print(f"  lost:      {line}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", help=".mcap files or folders of them")
    ap.add_argument("--json", action="store_true", help="one JSON object per file")
    ap.add_argument("--recover", metavar="OUT", help="rewrite the (single) file whole into OUT, then inspect OUT")
    args = ap.parse_args(argv)
    worst = 0
    try:
        files = recording_files(args.files)
    except RecordingError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.recover:
        if len(files) != 1:
            print("error: --recover takes exactly one file", file=sys.stderr)
            return 2
        try:
            rep = recover(files[0], args.recover)
        except (RecordingError, OSError) as err:  # unreadable: nothing to recover
            text = str(err)
            if str(files[0]) not in text:
                text = f"{files[0]}: {text}"
            print("error: cannot recover " + " ".join(text.split()), file=sys.stderr)
            return 2
        print(json.dumps(rep.to_dict()) if args.json else
              f"recovered {rep.messages} messages ({rep.episodes_ended} episodes ended, {rep.episodes_cut} cut off) "
              f"from {rep.source}; {rep.bytes_lost} bytes lost -> {rep.out}")
        files = [Path(args.recover)]
    for f in files:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                info = inspect_recording(f)
        except RecordingError as err:
            print(json.dumps({"path": str(f), "status": "unreadable", "error": str(err)}) if args.json
                  else f"{f}\n  status:    unreadable: {err}")
            worst = 2
            continue
        worst = max(worst, 0 if info["status"] == "complete" else 1)
        print(json.dumps(info)) if args.json else print_info(info)
    return worst


if __name__ == "__main__":
    try:
        code = main()
        sys.stdout.flush()
    except BrokenPipeError:  # `mcap_info.py --json ... | head`: the reader left; say nothing more
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        code = 1
    sys.exit(code)
