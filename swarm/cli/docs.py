"""docs/cli.md from the argument parsers: every command, argument and option with its help.

    python -m swarm.cli.docs > docs/cli.md

The text is made from the parsers alone, never from ``--help`` (which wraps to the terminal's
width), so it is the same on every machine; tests/test_cli_docs.py fails when docs/cli.md is
not what this prints.
"""

from __future__ import annotations

import argparse
import sys
import textwrap

WIDTH = 96  # columns of the wrapped paragraphs and bullets

HEADER = """\
# Command line

Every `swarm` command, argument and option with its help, generated from the argument parsers
by `python -m swarm.cli.docs > docs/cli.md` (do not edit by hand: tests/test_cli_docs.py fails
when this file is stale). Every command also takes `-h`/`--help`. Bad usage or bad input ends
in one line on stderr, `swarm COMMAND: error: ...`, and exit code 2.
"""


def commands(root: argparse.ArgumentParser) -> dict[str, tuple[str, argparse.ArgumentParser]]:
    """Each subcommand of ``root``: name -> (its one-line help, its parser), in order."""
    sub = next(a for a in root._actions if isinstance(a, argparse._SubParsersAction))
    helps = {a.dest: a.help or "" for a in sub._choices_actions}
    return {name: (helps.get(name, ""), p) for name, p in sub.choices.items()}


def _documented(p: argparse.ArgumentParser) -> list[argparse.Action]:
    """The arguments of ``p`` a reader is told about (not ``--help``, nothing suppressed)."""
    return [a for a in p._actions if not isinstance(a, argparse._HelpAction | argparse.
            _SubParsersAction) and a.help is not argparse.SUPPRESS]


def _metavar(a: argparse.Action) -> str:
    if a.metavar is not None:
        return str(a.metavar)
    if a.choices is not None:
        return "{" + ",".join(map(str, a.choices)) + "}"
    return a.dest.upper() if a.option_strings else a.dest


def _term(a: argparse.Action) -> str:
    """How ``a`` is written: ``--out OUT``, ``-h, --help``, ``config``."""
    if not a.option_strings:
        return _metavar(a)
    value = "" if a.nargs == 0 else f" {_metavar(a)}"
    return ", ".join(f"{s}{value}" for s in a.option_strings)


def usage(prog: str, p: argparse.ArgumentParser) -> str:
    """``prog``'s usage: positionals first, then options (optional ones in brackets)."""
    words = [prog]
    for a in _documented(p):
        if not a.option_strings:
            words.append(_metavar(a))
    for a in _documented(p):
        if a.option_strings:
            word = a.option_strings[-1] + ("" if a.nargs == 0 else f" {_metavar(a)}")
            words.append(word if a.required else f"[{word}]")
    if any(isinstance(a, argparse._SubParsersAction) for a in p._actions):
        words.append("COMMAND ...")
    # A no-break space inside each word: a line may end between words, never inside one.
    text = textwrap.fill(" ".join(w.replace(" ", "\u00a0") for w in words), WIDTH,
                         subsequent_indent="    ", break_on_hyphens=False,
                         break_long_words=False)
    return text.replace("\u00a0", " ")


def _help(prog: str, a: argparse.Action) -> str:
    """``a``'s help as ``--help`` shows it (``%(default)s`` and the like filled in), with what
    the help does not say itself: that it is required, repeatable, one of a group."""
    text = argparse.HelpFormatter(prog)._expand_help(a) if a.help else ""
    more = []
    if a.required and a.option_strings:
        more.append("required")
    if isinstance(a, argparse._AppendAction) and "repeat" not in text:
        more.append("repeatable")
    return " ".join([text, *([f"({', '.join(more)})"] if more else [])]).strip()


def _bullet(term: str, text: str) -> str:
    return textwrap.fill(f"- `{term}`: {text}" if text else f"- `{term}`", WIDTH,
                         subsequent_indent="  ", break_on_hyphens=False,
                         break_long_words=False)


def _exclusive(p: argparse.ArgumentParser) -> list[str]:
    return [" and ".join(f"`{a.option_strings[-1]}`" for a in g._group_actions)
            + ": give one at most" for g in p._mutually_exclusive_groups]


def section(prog: str, summary: str, p: argparse.ArgumentParser) -> str:
    """The Markdown section of one command."""
    lines = [f"## {prog}", ""]
    for text in (summary, p.description):
        if text:
            lines += [textwrap.fill(text, WIDTH, break_on_hyphens=False), ""]
    lines += ["```", usage(prog, p), "```", ""]
    actions = _documented(p)
    for title, chosen in (("Arguments", [a for a in actions if not a.option_strings]),
                          ("Options", [a for a in actions if a.option_strings])):
        if chosen:
            lines += [f"{title}:", ""] + [_bullet(_term(a), _help(prog, a)) for a in chosen]
            lines.append("")
    if groups := _exclusive(p):
        lines += [f"{g}." for g in groups] + [""]
    if p.epilog:
        lines += ["```", p.epilog.rstrip(), "```", ""]
    return "\n".join(lines)


def markdown(root: argparse.ArgumentParser | None = None) -> str:
    """docs/cli.md: the ``swarm`` command (``root``, by default :func:`swarm.cli.parser`)."""
    if root is None:
        from swarm.cli import parser

        root = parser()
    subs = commands(root)
    table = ["| command | what it does |", "| --- | --- |"]
    table += [f"| [`swarm {name}`](#swarm-{name}) | {summary} |"
              for name, (summary, _) in subs.items()]
    parts = [HEADER, section("swarm", "", root), *table, ""]
    parts += [section(prog, summary, p) for name, (summary, p) in subs.items()
              for prog, summary, p in _with_subcommands(f"swarm {name}", summary, p)]
    return "\n".join(parts).rstrip() + "\n"


def _with_subcommands(prog: str, summary: str, p: argparse.ArgumentParser
                      ) -> list[tuple[str, str, argparse.ArgumentParser]]:
    """``(prog, summary, parser)`` of a command, then of each of its subcommands, depth first
    (``swarm study``, ``swarm study reproduce``)."""
    found = [(prog, summary, p)]
    if any(isinstance(a, argparse._SubParsersAction) for a in p._actions):
        for name, (text, sub) in commands(p).items():
            found += _with_subcommands(f"{prog} {name}", text, sub)
    return found


if __name__ == "__main__":
    sys.stdout.write(markdown())
