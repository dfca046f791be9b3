"""python -m lerobot_policy_levr_replay --repo-id ID --root DIR --out POLICY_DIR [--first-episode K]"""

from __future__ import annotations

import argparse
import sys

from lerobot_policy_levr_replay.make import make_policy_dir


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lerobot_policy_levr_replay",
                                 description="Write a lerobot-eval --policy.path that replays a dataset's episodes.")
    ap.add_argument("--repo-id", required=True, help="the dataset's repo id (as exported)")
    ap.add_argument("--root", default=None, help="the dataset's local directory")
    ap.add_argument("--out", required=True, help="the policy directory to write")
    ap.add_argument("--first-episode", type=int, default=0, help="dataset episode of the first evaluation episode")
    a = ap.parse_args(argv)
    try:
        out = make_policy_dir(a.repo_id, a.root, a.out, a.first_episode)
    except (ValueError, FileNotFoundError, OSError) as e:
        print(f"levr_replay: {e}", file=sys.stderr)
        return 2
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
