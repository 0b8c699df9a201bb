"""``python -m ringbox``: the ringbox command."""

from ringbox.cli import main

if __name__ == "__main__":
    main()
