"""Every repository path the documentation names exists in the repository.

Documents: README.md and every ``docs/**/*.md``.

What counts as a repository path:

1. The target of every relative Markdown link or image, ``[text](target)``, resolved against the
   directory of the document that contains it (as GitHub renders it); URLs and ``#anchors`` are skipped.
2. Anywhere else in the text (prose, inline code, fenced code blocks), every token that starts with
   one of ``PREFIXES`` (``src/``, ``tests/``, ``benchmarks/``, ``docs/``, ``experiments/``, ``.ci/``),
   resolved against the repository root, and every token that starts with a subpackage of
   ``src/myodex`` (``env/``, ``rl/``, ``tasks/``, ``analysis/``, ``experiments/``), resolved against
   ``src/myodex/`` (the docs name modules relative to the package: ``env/muscle_hold.py``); a name that
   is both (``experiments/``) may be either. A token glued to a preceding path character
   (``/tmp/docs/x``, ``runs/x/docs/y``) is not such a token. Globs (``docs/results/synergy/*/vaf.png``)
   and brace lists (``iter_{1,2}.zip``) must match at least one file; a trailing ``/`` names a
   directory. Bare file names (``config.py``) are not checked.

Not checked, because they are not meant to exist before a command runs (or exist elsewhere):

- outputs: a path right after an output option or a shell redirection (``--out``, ``--out-dir``,
  ``--output``, ``-o``, ``--run-dir``, ``--run-root``, ``>``, ``>>``, ``tee``), and anything under a
  directory that is not one of the prefixes (``runs/``, ``out/``, ``/tmp``, ``fly.mp4``) -- those
  are never candidates in the first place;
- files of another project: a path written right after that project's name (``TCDM
  `experiments/agent/ppo.yaml```; the names are ``OTHER_PROJECTS``).

"Exists in the repository" means tracked by git or new and not ignored
(``git ls-files --cached --others --exclude-standard``), so a file that only exists because a local
command wrote it to an ignored place does not count; without git, the working tree is used.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path, PurePosixPath

import pytest

ROOT = Path(__file__).resolve().parents[1]
PREFIXES = ("src", "tests", "benchmarks", "docs", "experiments", ".ci")
OTHER_PROJECTS = ("TCDM", "myosuite", "MuJoCo", "Playground", "stable-baselines3", "SB3")
OUTPUT_BEFORE = re.compile(r"(?:--out|--out-dir|--output|-o|--run-dir|--run-root|(?<![-=<])>>?|\btee)[ =]+[`'\"]?$")
PROJECT_BEFORE = re.compile(r"\b(?:" + "|".join(map(re.escape, OTHER_PROJECTS)) + r")(?:'s)?\s+`?$")
LINK = re.compile(r"\]\(\s*([^)\s]+)(?:\s+\"[^\"]*\")?\s*\)")
PACKAGE = "src/myodex"


def _repository_files() -> set[str]:
    try:
        listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                                capture_output=True, text=True, check=True).stdout.splitlines()
    except (OSError, subprocess.CalledProcessError):
        listed = [str(p.relative_to(ROOT)) for p in ROOT.rglob("*") if p.is_file() and ".git" not in p.parts]
    return {PurePosixPath(p).as_posix() for p in listed if (ROOT / p).exists()}  # deleted, not yet staged: gone


FILES = _repository_files()
DIRECTORIES = {str(parent) for f in FILES for parent in PurePosixPath(f).parents if str(parent) != "."}
SUBPACKAGES = tuple(sorted(PurePosixPath(f).parent.name for f in FILES
                           if f.startswith(PACKAGE + "/") and f.count("/") == 3 and f.endswith("/__init__.py")))
PATH_TOKEN = re.compile(r"(?<![\w./~$-])(?:" + "|".join(map(re.escape, sorted(set(PREFIXES) | set(SUBPACKAGES))))
                        + r")/[\w.*{},/-]*")
DOCUMENTS = sorted(f for f in FILES if f == "README.md" or (f.startswith("docs/") and f.endswith(".md")))


def _expand_braces(pattern: str) -> list[str]:
    match = re.search(r"\{([^{}]*)\}", pattern)
    if not match:
        return [pattern]
    return [out for option in match.group(1).split(",")
            for out in _expand_braces(pattern[: match.start()] + option + pattern[match.end():])]


def _exists(path: str) -> bool:
    """``path`` (relative to the root, POSIX) names a repository file or directory, or a glob matching one."""
    for candidate in _expand_braces(path):
        candidate = candidate.rstrip("/") if candidate != "/" else candidate
        if "*" in candidate:
            pattern = re.compile("^" + ".*?".join(re.escape(p).replace(r"\*", "[^/]*") for p in candidate.split("**")) + "$")
            if not any(pattern.match(f) for f in FILES | DIRECTORIES):
                return False
        elif candidate not in FILES and candidate not in DIRECTORIES:
            return False
    return True


def _normalise(path: str) -> str:
    return PurePosixPath(*[p for p in PurePosixPath(path).parts if p != "."]).as_posix() if path else path


def _resolve_link(document: str, target: str) -> str | None:
    """A link target relative to ``document``'s directory, as a root-relative path (None: not a file link)."""
    target = target.split("#", 1)[0].strip("<>")
    if not target or re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", target):  # anchors, http:, mailto:
        return None
    parts: list[str] = [] if target.startswith("/") else list(PurePosixPath(document).parent.parts)
    for part in PurePosixPath(target.lstrip("/")).parts:
        if part == "..":
            if not parts:
                return "../" + target  # outside the repository: reported as missing
            parts.pop()
        elif part != ".":
            parts.append(part)
    return "/".join(parts) + ("/" if target.endswith("/") else "")


def named_paths(document: str, text: str) -> list[tuple[int, str, list[str]]]:
    """(line, path as written, the root-relative candidates of which one must exist) for ``document``."""
    line_of = lambda pos: text.count("\n", 0, pos) + 1
    found = []
    for match in LINK.finditer(text):
        resolved = _resolve_link(document, match.group(1))
        if resolved is not None:
            found.append((line_of(match.start()), match.group(1), [resolved]))
    for match in PATH_TOKEN.finditer(text):
        before = text[max(0, match.start() - 40): match.start()]
        if OUTPUT_BEFORE.search(before) or PROJECT_BEFORE.search(before):
            continue
        path = match.group(0).rstrip(".,")
        if path.endswith("}") and "{" not in path:  # a closing brace of the surrounding text
            path = path[:-1]
        top = path.split("/", 1)[0]
        bases = ([""] if top in PREFIXES else []) + ([PACKAGE + "/"] if top in SUBPACKAGES else [])
        found.append((line_of(match.start()), path, [_normalise(base + path) + ("/" if path.endswith("/") else "")
                                                      for base in bases]))
    return found


def test_there_are_documents_to_check():
    assert "README.md" in DOCUMENTS and "docs/environment.md" in DOCUMENTS and len(DOCUMENTS) >= 8


@pytest.mark.parametrize("document", DOCUMENTS)
def test_every_path_a_document_names_exists(document):
    text = (ROOT / document).read_text()
    missing = [f"{document}:{line}: {written}" for line, written, candidates in named_paths(document, text)
               if not any(_exists(c) for c in candidates)]
    assert not missing, "paths named in the docs that are not in the repository:\n" + "\n".join(missing)


def test_the_path_rules_on_constructed_text():
    """The rules above, on text whose answer is known (this guards the checker itself)."""
    text = "\n".join([
        "See `docs/environment.md` and [curves](results/training/duck-lift_curves.png).",
        "Run `python benchmarks/nope.py --out docs/results/new.json > docs/results/log.txt`.",
        "TCDM `experiments/agent/ppo.yaml`; written to /tmp/docs/x and runs/a/tests/b.",
        "Figures: `docs/results/synergy/*/vaf.png`, `docs/results/training/{duck-lift,myodex14}_config.json`.",
        "[gone](../missing.md) [web](https://example.com/docs/x) [anchor](#physics)",
        "`src/myodex/`: `assets.py` -> `experiments/` (specs) -> `env/kinematics.py`, `rl/nope.py`.",
    ])
    found = {written: candidates for _, written, candidates in named_paths("docs/learning.md", text)}
    assert set(found) == {"docs/environment.md", "results/training/duck-lift_curves.png", "benchmarks/nope.py",
                          "docs/results/synergy/*/vaf.png", "docs/results/training/{duck-lift,myodex14}_config.json",
                          "../missing.md", "src/myodex/", "experiments/", "env/kinematics.py", "rl/nope.py"}
    assert found["results/training/duck-lift_curves.png"] == ["docs/results/training/duck-lift_curves.png"]
    assert found["experiments/"] == ["experiments/", "src/myodex/experiments/"]
    assert found["env/kinematics.py"] == ["src/myodex/env/kinematics.py"]
    missing = {w for w, c in found.items() if not any(_exists(x) for x in c)}
    assert missing == {"benchmarks/nope.py", "../missing.md", "rl/nope.py"}
    assert not _exists("docs/results/training/{duck-lift,nope}_config.json") and not _exists("experiments/")


# ---------------------------------------------------------------------------- commands
# The commands the docs show (inline code and fenced code blocks): ``myodex`` subcommands must exist
# and every ``--option`` written after one must be an option of that subcommand; the same for the
# options of ``python benchmarks/<script>.py``. A command starts a code span or a code line
# (after ``$ ``, ``VAR=value`` or a ``.venv/bin/`` prefix) or follows ``;``, ``&&``, ``||`` or ``|``.
FENCE = re.compile(r"^```[^\n]*\n(.*?)^```", re.S | re.M)
CODE_SPAN = re.compile(r"`([^`\n]+)`")
COMMAND_SPLIT = re.compile(r"\s*(?:&&|\|\||;|\|)\s*")
LEADING = re.compile(r"^(?:\$\s+|[A-Z_][A-Z0-9_]*=\S*\s+)*(?:\.venv/bin/|\./)?")


def code_commands(text: str) -> list[tuple[int, str]]:
    """(line, command) for every command in a code span or a fenced code line of ``text``."""
    line_of = lambda pos: text.count("\n", 0, pos) + 1
    segments = []
    for fence in FENCE.finditer(text):
        start = fence.start(1)
        for logical in re.split(r"(?<!\\)\n", fence.group(1)):
            segments.append((line_of(start), logical.replace("\\\n", " ")))
            start += len(logical) + 1
    outside = FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), text)
    segments += [(line_of(m.start()), m.group(1)) for m in CODE_SPAN.finditer(outside)]
    commands = []
    for line, segment in sorted(segments, key=lambda s: s[0]):
        segment = re.split(r"\s#", segment, maxsplit=1)[0]  # shell comment
        commands += [(line, LEADING.sub("", part.strip())) for part in COMMAND_SPLIT.split(segment) if part.strip()]
    return commands


def _subcommands(parser):
    import argparse

    return next((a.choices for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)


def command_problems(command: str) -> list[str]:
    """What is wrong with one documented command line (empty: nothing, or not a command we check)."""
    words = command.split()
    flags = lambda rest: [w.strip("[]()").split("=", 1)[0] for w in rest if w.strip("[]()").startswith("--")
                          and w.strip("[]()") != "--"]
    if words[:1] == ["myodex"]:
        from myodex.cli import build_parser

        parser, path, rest = build_parser(), ["myodex"], words[1:]
        while (choices := _subcommands(parser)) is not None:
            if not rest or rest[0].startswith(("-", "[")):
                break
            if rest[0] not in choices:
                return [f"`{' '.join(path)}` has no subcommand {rest[0]!r} (it has {', '.join(choices)})"]
            parser, path, rest = choices[rest[0]], path + [rest[0]], rest[1:]
        known = {option for action in parser._actions for option in action.option_strings}
        return [f"`{' '.join(path)}` has no option {flag}" for flag in flags(rest) if flag not in known]
    if len(words) >= 2 and re.fullmatch(r"(?:\S*/)?python3?", words[0]) and words[1].startswith("benchmarks/"):
        script = ROOT / words[1]
        if not script.is_file():
            return [f"no script {words[1]}"]
        known = set(re.findall(r"add_argument\(\s*[\"'](--[\w-]+)[\"']", script.read_text())) | {"--help"}
        return [f"{words[1]} has no option {flag}" for flag in flags(words[2:]) if flag not in known]
    return []


@pytest.mark.parametrize("document", DOCUMENTS)
def test_every_command_a_document_shows_has_those_options(document):
    problems = [f"{document}:{line}: {command!r}: {problem}" for line, command in code_commands((ROOT / document).read_text())
                for problem in command_problems(command)]
    assert not problems, "commands in the docs that the CLI does not take:\n" + "\n".join(problems)


def test_the_command_rules_on_constructed_text():
    text = "\n".join([
        "Run `myodex bench env --seconds 10 --json` or `myodex bench env --secs 3`; `myodex eval RUN [--expected]`.",
        "```bash",
        "$ .venv/bin/myodex train --tasks duck-lift \\",
        "    --iterations 3 --bogus 1   # --not-checked in a comment",
        "myodex tasks --set mouse-lfit; echo $?",
        "python benchmarks/env_throughput.py --seconds 20 --physics-seconds 90 --out x.json",
        "python benchmarks/env_throughput.py --track-env mouse-lift",
        "myodex frobnicate --all",
        "TrainConfig as JSON + myodex version",
        "```",
    ])
    problems = [p for _, c in code_commands(text) for p in command_problems(c)]
    assert problems == [
        "`myodex bench env` has no option --secs",
        "`myodex train` has no option --bogus",
        "benchmarks/env_throughput.py has no option --track-env",
        "`myodex` has no subcommand 'frobnicate' (it has " + ", ".join(_subcommands(__import__("myodex.cli").cli.build_parser())) + ")",
    ]
