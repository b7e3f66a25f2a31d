"""``python -m lumiform.cli``: the ``lumiform`` command."""

from lumiform.cli import run

if __name__ == "__main__":
    run()
