"""ringbox: a local shearing-box N-body simulator of dense self-gravitating planetary rings."""

__version__ = "0.1.0"
