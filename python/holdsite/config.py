"""Reading holdsite configuration files (TOML). One [detector] table configures the vision.

The keys come from one place, the C++ key table (src/control/config.cpp), read through
``_core.config_keys()``: their names, types, defaults and documentation. ``python -m holdsite.config
--docs`` prints the key list of docs/cli.md from it, ``--update-docs docs/cli.md`` rewrites that
list in place (tests/cli/test_config_keys.py checks that the two agree).
"""

from __future__ import annotations

import argparse
import os
import sys
import tomllib

from . import _core

_PY_TYPES = {"int": int, "float": float, "bool": bool, "str": str}


def config_keys() -> list[dict]:
    """Every controller configuration key: table, name, type, default, default_toml, doc, field."""
    return _core.config_keys()


def config_value(text: str, table: str, name: str):
    """What [table] name resolves to in the controller configuration ``text``: the default, then
    the hand's values ([arm] hand), then the text's own keys. ConfigError (a ValueError) for a
    bad configuration or an unknown key."""
    return _core.config_value(text, table, name)


# The [detector] keys that configure a DetectorConfig (the table's `method` picks the proposer
# and belongs to the controller), with their Python types.
DETECTOR_KEYS = {k["name"]: _PY_TYPES[k["type"]] for k in config_keys()
                 if k["table"] == "detector" and k["field"].startswith("detector.")}


def detector_config_from_mapping(table: dict, *, source: str = "config") -> _core.DetectorConfig:
    unknown = set(table) - set(DETECTOR_KEYS)
    if unknown:
        raise ValueError(f"{source}: unknown key(s) in [detector]: {', '.join(sorted(unknown))}; "
                         f"expected some of {', '.join(DETECTOR_KEYS)}")
    kwargs = {}
    for key, value in table.items():
        want = DETECTOR_KEYS[key]
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, want) or (isinstance(value, bool) and want is not bool):
            raise ValueError(f"{source}: [detector] {key} must be {want.__name__}, got {value!r}")
        kwargs[key] = value
    try:
        return _core.DetectorConfig(**kwargs)
    except ValueError as exc:
        raise ValueError(f"{source}: [detector]: {exc}") from None


MAX_CONFIG_BYTES = 1 << 20  # a configuration is a short text file (the C++ parser refuses more too)


def read_config_text(path: str | os.PathLike) -> str:
    """The text of a configuration file, or a ValueError / FileNotFoundError naming the file and
    what is wrong with it: missing, a directory, unreadable, too large, or not UTF-8 text."""
    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no such config file")
    if os.path.isdir(path):
        raise ValueError(f"{path}: is a directory; expected a configuration file (TOML text)")
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read the config file ({exc.strerror or exc})") from None
    if len(data) > MAX_CONFIG_BYTES:
        raise ValueError(f"{path}: more than {MAX_CONFIG_BYTES} bytes; a configuration file is at most 1 MiB of TOML text")
    # The first byte that cannot be text, as the C++ parser finds it: a control character other
    # than tab and line ends, or one that is not UTF-8.
    bad = next((i for i, b in enumerate(data) if (b < 0x20 and b not in (9, 10, 13)) or b == 0x7F), len(data))
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        bad = min(bad, exc.start)
    if bad < len(data):
        raise ValueError(f"{path}: not a text file (byte 0x{data[bad]:02x} at offset {bad}); expected TOML text in UTF-8")
    return text


def check_config_text(text: str, source: str) -> None:
    """Every table, key and value of a controller configuration checked by the one C++ parser
    (unknown tables and keys, types, ranges, how keys fit together); ValueError naming the file,
    the line, the key, the value and what was expected."""
    _core.check_controller_config(text, source)


def load_toml(path: str | os.PathLike) -> dict:
    path = os.fspath(path)
    text = read_config_text(path)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML ({exc})") from None


def load_detector_config(path: str | os.PathLike) -> _core.DetectorConfig:
    """The [detector] table of a cell.toml. The whole file is checked as holdsited checks it, so a
    mistyped table (``[detectr]``) or key is an error, not silently a default."""
    path = os.fspath(path)
    text = read_config_text(path)
    check_config_text(text, path)
    data = load_toml(path)
    # The table's controller-only keys (method: the proposer) are the controller's, checked above.
    table = {k: v for k, v in data.get("detector", {}).items() if k in DETECTOR_KEYS}
    return detector_config_from_mapping(table, source=path)


# docs/cli.md: the fenced TOML block after this heading is generated.
CLI_DOCS_HEADING = "### `cell.toml`: every key with its default (`holdsited --print-config`)"


def docs_block() -> str:
    """The key list of docs/cli.md: every key with its default and meaning, as a fenced TOML block."""
    return "```toml\n" + _core.describe_controller_config() + "```\n"


def update_cli_docs(text: str, *, source: str = "docs/cli.md") -> str:
    """`text` (docs/cli.md) with its generated key list replaced by docs_block()."""
    head = text.find(CLI_DOCS_HEADING)
    if head < 0:
        raise ValueError(f"{source}: no heading {CLI_DOCS_HEADING!r} to put the key list under")
    start = text.find("```toml\n", head)
    end = text.find("```\n", start + len("```toml\n")) if start >= 0 else -1
    if start < 0 or end < 0:
        raise ValueError(f"{source}: no ```toml ... ``` block after {CLI_DOCS_HEADING!r}")
    return text[:start] + docs_block() + text[end + len("```\n"):]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m holdsite.config",
                                description="The controller's configuration keys, from the C++ key table.")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--docs", action="store_true", help="print docs/cli.md's key list (a fenced TOML block)")
    g.add_argument("--update-docs", metavar="CLI.md", help="rewrite that file's key list in place")
    args = p.parse_args(argv)
    if args.docs:
        sys.stdout.write(docs_block())
        return 0
    with open(args.update_docs, encoding="utf-8") as f:
        text = f.read()
    new = update_cli_docs(text, source=args.update_docs)
    if new != text:
        with open(args.update_docs, "w", encoding="utf-8") as f:
            f.write(new)
    print(f"{args.update_docs}: key list {'rewritten' if new != text else 'already up to date'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
