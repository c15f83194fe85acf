"""``python reproduce_child.py reproduce chslow --out DIR ...``: the hydrobs command with the
toy chapters of slow_chapter.py registered (the child process of the kill tests in
tests/test_output_safety.py)."""

import sys

if __name__ == "__main__":
    import slow_chapter
    from hydrobs import cli
    from hydrobs.scenarios import registry

    registry._discover = lambda: (dict(slow_chapter.CHAPTERS), {})
    sys.exit(cli.main(sys.argv[1:]))
