"""The documentation against the code.

(a) every `vinetrain CMD ...` command line in README.md, docs/*.md and data/README.md (code blocks and inline
    code) names an existing command and only options that command has, and no more positional words than its
    visible arguments (the model is `--model` on every command, synth's folder `--out`: the old positional
    spellings, kept hidden for scripts, are not taught);
(b) docs/settings.md is what scripts/settings_reference.py generates now;
(c) every relative link in those pages points to an existing file of the repository (and, for a link with an
    anchor, to an existing heading).

Each failure names the file and line that are wrong.
"""

from __future__ import annotations

import bisect
import importlib.util
import math
import re
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest
import typer

import vinetrain.cli

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), ROOT / "data" / "README.md"]

FENCE = re.compile(r"^\s*(```|~~~)")
INLINE_CODE = re.compile(r"(`+)((?:(?!\n[ \t]*\n).)+?)\1", re.DOTALL)  # may wrap a line, not a paragraph
# `vinetrain` as a word of a command line: at the start, after a space, `/` (.venv/bin/vinetrain) or `(`; then the
# command name. `vinetrain.world`, `vinetrain/` and `vinetrain[bags]` are not command lines.
COMMAND = re.compile(r"(?:^|(?<=[\s/(]))vinetrain[ \t]+(\S+)(.*)", re.DOTALL)
OPTION = re.compile(r"(?<![\w.-])(--?[A-Za-z][\w-]*)")
# `--ros-args` hands the rest of a ros-node line to ROS, whose arguments are not vinetrain's options.
SHELL_SEPARATOR = re.compile(r"\s(?:&&|\|\||;|\||>|<|--ros-args)\s|`")
LINK = re.compile(r"!?\[(?:[^\]\\]|\\.)*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
REFERENCE = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s|$)")
HEADING = re.compile(r"^\s{0,3}(#{1,6})\s+(.*?)\s*#*\s*$")


def rel(path: Path) -> str:
    return str(path.relative_to(ROOT))


@dataclass(frozen=True)
class Command:
    options: frozenset[str]  # long, short, --no- forms and --help
    flags: frozenset[str]  # those of them that take no value
    arguments: float  # positional words it takes: its visible arguments (inf for a list); hidden ones not counted


@cache
def cli() -> tuple[dict[str, Command], Command]:
    """Each command's options and arguments, and the root command's."""
    group = typer.main.get_command(vinetrain.cli.app)

    def describe(command) -> Command:  # noqa: ANN001
        options, flags = {"--help"}, {"--help"}
        subcommands = getattr(command, "commands", {})
        arguments = math.inf if subcommands else 0  # a group (`vinetrain data get`): its commands' options
        for sub in subcommands.values():
            found = describe(sub)
            options |= found.options
            flags |= found.flags
        for param in command.params:
            names = [o for o in [*param.opts, *getattr(param, "secondary_opts", [])] if o.startswith("-")]
            options.update(names)
            if getattr(param, "is_flag", False) or getattr(param, "count", False):
                flags.update(names)
            if param.param_type_name == "argument" and not getattr(param, "hidden", False):
                arguments += math.inf if param.nargs == -1 else param.nargs
        return Command(frozenset(options), frozenset(flags), arguments)

    return {name: describe(command) for name, command in group.commands.items()}, describe(group)


def positional_words(rest: str, command: Command) -> list[str]:
    """The words of a command line that are neither an option nor an option's value: `[--x V]` (an optional part)
    and `(--a A / --b)` (one of them) read as `--x V` and `--a A --b`; `...` (and more) and ROS remappings
    (`_v_max:=0.5`, which ros-node hands to ROS) left out."""
    words, value_next = [], False
    for word in (w.strip("[]()") for w in rest.split()):
        if not word or set(word) <= {".", "/", "|"} or ":=" in word:
            continue
        if value_next:
            value_next = False
        elif word.startswith("-"):
            value_next = "=" not in word and word not in command.flags
        else:
            words.append(word)
    return words


def split_page(path: Path) -> tuple[list[tuple[int, str]], list[tuple[int, str]]]:
    """(line number, text) of the page's code-block lines, and of its prose lines (inline code and links live
    there). A shell line continued with a trailing backslash is joined to the next, under the first one's number."""
    code, prose = [], []
    in_fence, pending, pending_line = False, "", 0
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if FENCE.match(line):
            in_fence = not in_fence
            continue
        if not in_fence:
            prose.append((number, line))
            continue
        if pending:
            line, number = pending + " " + line.strip(), pending_line
        if line.rstrip().endswith("\\"):
            pending, pending_line = line.rstrip()[:-1], number
            continue
        pending = ""
        code.append((number, line))
    return code, prose


def strip_comment(line: str) -> str:
    """A shell line without its `# comment`."""
    return re.split(r"(?:^|\s)#", line, maxsplit=1)[0]


def command_lines(path: Path) -> list[tuple[int, str]]:
    """(line number, text from `vinetrain` on) of every vinetrain command line on the page."""
    code, _ = split_page(path)
    snippets = [(number, strip_comment(line)) for number, line in code]
    # Inline code may wrap onto the next line of a paragraph: search the prose as one text, then map back.
    text, starts = prose_text(path)
    for match in INLINE_CODE.finditer(text):
        snippets.append((line_at(starts, match.start(2)), match.group(2).replace("\n", " ")))
    found = []
    for number, snippet in snippets:
        for match in COMMAND.finditer(snippet):
            found.append((number, match.group(0)))
    return found


def check_command(text: str) -> str | None:
    """What is wrong with one command line, or None."""
    commands, root_options = cli()
    match = COMMAND.match(text)
    name, rest = match.group(1), match.group(2)
    rest = SHELL_SEPARATOR.split(" " + rest, maxsplit=1)[0]
    name = name.strip("`'\",.:;)")
    command = None
    if name.startswith("-"):  # `vinetrain --version`
        allowed, rest, where = root_options.options, f"{name} {rest}", "vinetrain"
    elif name.isupper():  # a placeholder: `vinetrain COMMAND --help` takes only what every command takes
        allowed, where = frozenset.intersection(*(c.options for c in commands.values())), f"every command ({name})"
    elif name not in commands:
        return f"`vinetrain {name}` is not a command (commands: {', '.join(sorted(commands))})"
    else:
        command, where = commands[name], f"vinetrain {name}"
        allowed = command.options
    unknown = []
    for option in OPTION.findall(rest):
        option = option.split("=", 1)[0]
        if option not in allowed and option not in unknown:
            unknown.append(option)
    if unknown:
        return f"`{where}` has no option {', '.join(unknown)}"
    if command is not None and len(words := positional_words(rest, command)) > command.arguments:
        return (f"`{where}` takes {command.arguments:g} positional argument(s), not {len(words)} "
                f"({' '.join(words)}): the model is given as --model, synth's folder as --out")
    return None


def test_command_lines_name_existing_commands_and_options() -> None:
    problems, checked = [], 0
    for page in PAGES:
        for number, text in command_lines(page):
            checked += 1
            problem = check_command(text)
            if problem:
                problems.append(f"{rel(page)}:{number}: {problem}\n    in: {' '.join(text.split())[:160]}")
    assert checked > 50, f"only {checked} vinetrain command lines found: is the parser still finding them?"
    assert not problems, "documented command lines that the CLI does not accept:\n" + "\n".join(problems)


def test_settings_reference_is_up_to_date() -> None:
    spec = importlib.util.spec_from_file_location("settings_reference", ROOT / "scripts" / "settings_reference.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    expected = module.render()
    target = ROOT / "docs" / "settings.md"
    assert target.exists(), "docs/settings.md is missing: run `python scripts/settings_reference.py`"
    current = target.read_text(encoding="utf-8")
    if current != expected:
        old, new = current.splitlines(), expected.splitlines()
        line = next((i for i, (a, b) in enumerate(zip(old, new, strict=False)) if a != b), min(len(old), len(new)))
        pytest.fail(
            f"docs/settings.md:{line + 1}: out of date with the settings dataclasses; run "
            f"`python scripts/settings_reference.py`\n    on disk:   {old[line] if line < len(old) else '(end)'}"
            f"\n    generated: {new[line] if line < len(new) else '(end)'}"
        )


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped (hyphens and underscores kept), spaces to
    hyphens."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link in a heading anchors on its text
    return re.sub(r"[^\w\- ]", "", text.strip().lower()).replace(" ", "-")


@cache
def anchors(path: Path) -> frozenset[str]:
    seen: dict[str, int] = {}
    found = set()
    _, prose = split_page(path)
    for _, line in prose:
        match = HEADING.match(line)
        if not match:
            continue
        base = slug(match.group(2))
        count = seen.get(base, 0)
        seen[base] = count + 1
        found.add(base if count == 0 else f"{base}-{count}")
    return frozenset(found)


def prose_text(path: Path) -> tuple[str, list[tuple[int, int]]]:
    """The page's prose (code blocks left out) as one text, and (offset, line number) of each of its lines, so
    that inline code and links which wrap onto the next line are found whole."""
    _, prose = split_page(path)
    starts, offset = [], 0
    for number, line in prose:
        starts.append((offset, number))
        offset += len(line) + 1
    return "\n".join(line for _, line in prose), starts


def line_at(starts: list[tuple[int, int]], offset: int) -> int:
    return starts[bisect.bisect_right(starts, (offset, float("inf"))) - 1][1]


def links(path: Path) -> list[tuple[int, str]]:
    """(line number, target) of every Markdown link and image outside code on the page."""
    text, starts = prose_text(path)
    text = INLINE_CODE.sub(lambda m: re.sub(r"[^\n]", " ", m.group(0)), text)  # same offsets, no code
    found = [(line_at(starts, m.start()), m.group(1)) for m in LINK.finditer(text)]
    for match in re.finditer(r"(?m)^.*$", text):
        found += [(line_at(starts, match.start()), m.group(1)) for m in REFERENCE.finditer(match.group(0))]
    return found


def check_link(page: Path, target: str) -> str | None:
    if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.IGNORECASE):  # http:, https:, mailto:
        return None
    path_part, _, anchor = target.partition("#")
    destination = (page.parent / path_part).resolve() if path_part else page
    if not destination.is_relative_to(ROOT):
        return f"link {target!r} points outside the repository ({destination})"
    if not destination.exists():
        return f"link {target!r}: {rel(destination)} does not exist"
    if anchor and destination.suffix == ".md" and anchor not in anchors(destination):
        return f"link {target!r}: {rel(destination)} has no heading with anchor #{anchor}"
    return None


def test_relative_links_resolve() -> None:
    problems, checked = [], 0
    for page in PAGES:
        for number, target in links(page):
            checked += 1
            problem = check_link(page, target)
            if problem:
                problems.append(f"{rel(page)}:{number}: {problem}")
    assert checked > 20, f"only {checked} links found: is the parser still finding them?"
    assert not problems, "broken links:\n" + "\n".join(problems)


# The checkers themselves, on lines that must fail and lines that must pass.

@pytest.mark.parametrize("text", [
    "vinetrain nosuchcommand --out x",
    "vinetrain export ckpt.pt -o m.onnx --profile",
    "vinetrain train --data ds --out r --no-such-option 3",
    "vinetrain COMMAND --out x",
    "vinetrain export ckpt.pt -o m.onnx",  # the old spellings, which still run but are not taught
    "vinetrain predict m.onnx frames --out look",
    "vinetrain synth data/synth --frames 4",
    "vinetrain evaluate [MODEL] --data ds",
])
def test_check_command_finds_wrong_lines(text: str) -> None:
    assert check_command(text) is not None


@pytest.mark.parametrize("text", [
    "vinetrain export --model ckpt.pt -o m.onnx --data ds --fp16 --no-optimize",
    "vinetrain export -m ckpt.pt -o m.onnx [--fp16 [--fp16-mode weights]] [--data DS ...]",
    "vinetrain predict --model m.onnx frames --out look --video look/o.mp4",
    "vinetrain synth --out data/synth --frames 4 --video",
    "vinetrain bench a.onnx b.onnx --torch best.pt --runtime=openvino",
    "vinetrain data get aghi2021 --out data/aghi",
    "vinetrain train --data ds --out r --set epochs=5 --config train_paper",
    "vinetrain COMMAND --help",
    "vinetrain --version",
    "vinetrain simulate --world straight|curved --oracle",
    "vinetrain demo --quick && make test",
])
def test_check_command_passes_right_lines(text: str) -> None:
    assert check_command(text) is None


def test_command_lines_are_found_in_code_and_wrapped_inline_code(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text("text `vinetrain demo\n--quick` and `vinetrain.world` and `pip install vinetrain[bags]`\n\n"
                    "```\n# vinetrain nothing here\nvinetrain train --data ds \\\n    --out r   # a comment --x\n"
                    ".venv/bin/vinetrain bench m.onnx\n```\n", encoding="utf-8")
    found = [(n, " ".join(t.split())) for n, t in command_lines(page)]
    assert (6, "vinetrain train --data ds --out r ") in [(n, t + " ") for n, t in found] or \
        (6, "vinetrain train --data ds --out r") in found
    assert (1, "vinetrain demo --quick") in found
    assert (8, "vinetrain bench m.onnx") in found
    assert len(found) == 3


def test_links_are_found_also_when_they_wrap(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text("See [the\nsettings](docs/settings.md#train) and `[not](a-link.md)`.\n\n```\n[no](code.md)\n```\n"
                    "![image](x.png)\n[ref]: other.md\n", encoding="utf-8")
    assert links(page) == [(1, "docs/settings.md#train"), (7, "x.png"), (8, "other.md")]


def test_slug_is_githubs() -> None:
    assert slug("The closed loop (`vinetrain simulate`)") == "the-closed-loop-vinetrain-simulate"
    assert slug("Installing on the robot's computer") == "installing-on-the-robots-computer"
    assert slug("`vinetrain build-dataset SRC... --out DS`") == "vinetrain-build-dataset-src---out-ds"
