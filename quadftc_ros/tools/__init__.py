"""Shells of the ``quadftc`` subcommands: argparse, files and printing around core calls."""
