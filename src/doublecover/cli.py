"""Command-line interface (filled in by the pipeline stage)."""


def main(argv: list[str] | None = None) -> int:
    return 0
