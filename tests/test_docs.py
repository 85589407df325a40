"""Every command and code block of README.md and docs/*.md runs here.

The documents' convention, for fenced code blocks:

    ```python                a Python script, run in the document's folder
    ```python file=NAME      writes NAME there, for later blocks (so does ```yaml file=NAME,
                             and any other language with file=)
    ```bash                  shell commands, run in order as one bash script in the document's
                             folder: each line (with its \\ continuations) must exit 0, or N
                             where it ends with a comment `# exit N`
    expect="TEXT"            on the opening fence, after the language, any number of times:
                             TEXT must appear in what the block printed (stdout and stderr)
    ```                      no language: output shown, not run

Each document runs its blocks in order in a temporary folder of its own that holds a copy of
the project's `configs/` (so every run writes its `runs/` there, never into the project), with a
trust file of its own.  Lines that install the project (`python3 -m venv`, `. .venv/bin/activate`,
`pip install`) are not run, since these tests run inside the installed project, nor is the test
suite's own command (`python -m pytest`); instead the README's test command is checked against
what `.ci/run` runs.  The documents run two at a time (results.md, the longest, beside the
others).
"""
from __future__ import annotations

import concurrent.futures
import glob
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOCS = ["README.md"] + sorted(os.path.relpath(p, ROOT) for p in glob.glob(os.path.join(ROOT, "docs", "*.md")))
RUN_LANGUAGES = {"python", "bash"}
FILE_LANGUAGES = {"python", "yaml", "text", "bash"}
SKIPPED = re.compile(r"^(python3? -m venv\b|\. \.venv/bin/activate$|(python3? -m )?pip install\b"
                     r"|python3? -m pytest\b)")
COMMANDS = ("optimize", "verify", "family", "sweep", "steady")
PLACEHOLDER = re.compile(r"(<|\.\.\.|\b(CONFIG|SOLUTION|FILE|DIR|ADDRESS|STATE|FROM|TO|N|K)\b)")
BLOCK_TIMEOUT = 900


@dataclass
class Block:
    doc: str
    line: int                 # of the opening fence, 1-based
    lang: str
    text: str
    file: str | None = None
    expects: list = field(default_factory=list)

    @property
    def where(self) -> str:
        return f"{self.doc}:{self.line}"


def parse_blocks(doc: str) -> list:
    """The fenced blocks of a document, with their info strings parsed."""
    lines = open(os.path.join(ROOT, doc), encoding="utf-8").read().splitlines()
    out, i = [], 0
    while i < len(lines):
        m = re.match(r"^```(.*)$", lines[i])
        if not m:
            i += 1
            continue
        info, start, body = m.group(1).strip(), i + 1, []
        i += 1
        while i < len(lines) and lines[i] != "```":
            body.append(lines[i])
            i += 1
        assert i < len(lines), f"{doc}:{start}: a code block that is never closed"
        i += 1
        lang = info.split()[0] if info else ""
        rest = info[len(lang):]
        expects = re.findall(r'expect="([^"]*)"', rest)
        files = re.findall(r"\bfile=(\S+)", rest)
        leftover = re.sub(r'expect="[^"]*"|\bfile=\S+', "", rest).strip()
        assert not leftover, f"{doc}:{start}: unknown words on the fence: {leftover!r}"
        assert len(files) <= 1, f"{doc}:{start}: one file= at most"
        out.append(Block(doc, start, lang, "\n".join(body) + "\n", files[0] if files else None, expects))
    return out


def command_lines(block: Block) -> list:
    """(command, expected exit code) for each line of a bash block, continuations joined,
    install and test-suite segments dropped."""
    joined, buf = [], ""
    for raw in block.text.splitlines():
        if raw.rstrip().endswith("\\"):
            buf += raw.rstrip()[:-1] + " "
            continue
        joined.append(buf + raw)
        buf = ""
    out = []
    for line in joined:
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        m = re.search(r"#\s*exit\s+(\d+)\s*$", line)
        code = int(m.group(1)) if m else 0
        command = re.sub(r"\s+#.*$", "", line) if m else line
        kept = [seg.strip() for seg in command.split(" && ") if not SKIPPED.match(seg.strip())]
        if kept:
            out.append((" && ".join(kept), code))
    return out


def all_blocks() -> dict:
    return {doc: parse_blocks(doc) for doc in DOCS}


# -- running a document ------------------------------------------------------------------------

@dataclass
class Step:
    block: Block
    seconds: float
    ok: bool
    output: str
    problem: str = ""


def _environment(folder: str) -> dict:
    env = dict(os.environ)
    env["PATH"] = os.path.dirname(sys.executable) + os.pathsep + env.get("PATH", "")
    from problems.sources import TRUST_ENV
    env[TRUST_ENV] = os.path.join(folder, ".trust", "trusted-sources")
    env["MPLBACKEND"] = "Agg"
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env[var] = "1"            # two documents run at once on a small machine
    return env


def _run(cmd: list, folder: str, env: dict) -> tuple:
    """(exit code, output) of a process in its own session; whatever it leaves running in
    that session (a block's background jobs) is stopped afterwards."""
    proc = subprocess.Popen(cmd, cwd=folder, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=BLOCK_TIMEOUT)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        return -1, out + f"\n[timed out after {BLOCK_TIMEOUT} s]"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
        except (ProcessLookupError, PermissionError):
            pass
    return proc.returncode, out


def _bash_script(block: Block) -> str:
    lines = ["set -u"]
    for k, (command, code) in enumerate(command_lines(block)):
        lines += [command,
                  f'__rc=$?; if [ "$__rc" -ne {code} ]; then echo "DOCS-FAILED command {k}: exit '
                  f'$__rc, expected {code}" >&2; exit 99; fi']
    return "\n".join(lines) + "\n"


def run_document(doc: str) -> list:
    """Run every block of a document in order in a folder of its own; the steps run."""
    folder = tempfile.mkdtemp(prefix="docs-" + os.path.basename(doc).replace(".md", "") + "-")
    shutil.copytree(os.path.join(ROOT, "configs"), os.path.join(folder, "configs"))
    os.makedirs(os.path.join(folder, ".blocks"))
    env, steps = _environment(folder), []
    try:
        for n, block in enumerate(parse_blocks(doc)):
            t0 = time.perf_counter()
            if block.file:
                path = os.path.join(folder, block.file)
                os.makedirs(os.path.dirname(path), exist_ok=True)
                with open(path, "w") as fh:
                    fh.write(block.text)
                continue
            if block.lang not in RUN_LANGUAGES:
                continue
            if block.lang == "python":
                script = os.path.join(folder, ".blocks", f"block{n}.py")
                with open(script, "w") as fh:
                    fh.write(block.text)
                code, out = _run([sys.executable, script], folder, env)
                problem = "" if code == 0 else f"exit {code}"
            else:
                if not command_lines(block):
                    continue
                code, out = _run(["bash", "-c", _bash_script(block)], folder, env)
                m = re.search(r"DOCS-FAILED command (\d+): (.*)", out)
                problem = "" if code == 0 else (
                    f"`{command_lines(block)[int(m.group(1))][0]}`: {m.group(2)}" if m else f"exit {code}")
            missing = [e for e in block.expects if e not in out]
            if missing and not problem:
                problem = f"expected in the output: {missing}"
            steps.append(Step(block, time.perf_counter() - t0, not problem, out, problem))
            if problem:
                break          # later blocks depend on this one
        assert os.path.isdir(os.path.join(folder, "runs")) or not any(
            s.block.lang == "bash" for s in steps), f"{doc}: no run wrote into the document's folder"
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return steps


@pytest.fixture(scope="session")
def document_runs(request):
    """Each selected document run once, two at a time, the longest first."""
    wanted = [item.callspec.params["doc"] for item in request.session.items
              if getattr(item, "originalname", "") == "test_every_block_of_the_document_runs"]
    order = sorted(set(wanted), key=lambda d: (d != "docs/results.md", DOCS.index(d)))
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=2)
    futures = {doc: pool.submit(run_document, doc) for doc in order}
    yield futures
    pool.shutdown(wait=True)


@pytest.mark.slow
@pytest.mark.parametrize("doc", DOCS)
def test_every_block_of_the_document_runs(doc, document_runs):
    steps = document_runs[doc].result()
    report = ", ".join(f"{s.block.line}: {s.seconds:.1f} s" for s in steps)
    failed = [s for s in steps if not s.ok]
    if failed:
        s = failed[0]
        tail = "\n".join(s.output.splitlines()[-40:])
        pytest.fail(f"{s.block.where}: {s.problem}\n--- output (last 40 lines) ---\n{tail}\n"
                    f"--- steps: {report}")
    runnable = [b for b in parse_blocks(doc) if b.lang in RUN_LANGUAGES and not b.file
                and (b.lang == "python" or command_lines(b))]
    assert len(steps) == len(runnable), report
    print(f"{doc}: {sum(s.seconds for s in steps):.1f} s ({report})")


# -- the convention, checked without running ---------------------------------------------------

def test_every_block_follows_the_convention():
    for doc, blocks in all_blocks().items():
        for b in blocks:
            assert b.lang in RUN_LANGUAGES | FILE_LANGUAGES | {""}, f"{b.where}: language {b.lang!r}"
            if b.lang in ("yaml", "text"):
                assert b.file, f"{b.where}: a {b.lang} block must say file=NAME (what runs uses it)"
            if b.file:
                assert not b.expects, f"{b.where}: a file= block prints nothing to expect"
                assert not os.path.isabs(b.file) and ".." not in b.file.split("/"), b.where
            if not b.lang:
                assert not b.expects, f"{b.where}: output shown is not run"


def test_every_file_a_document_writes_is_used_later():
    for doc, blocks in all_blocks().items():
        for k, b in enumerate(blocks):
            if b.file:
                later = "".join(c.text for c in blocks[k + 1:] if c.lang)
                assert b.file in later or os.path.basename(b.file) in later, \
                    f"{b.where}: {b.file} is written but no later block uses it"


def test_every_command_named_in_the_text_is_run():
    """An inline `optimize configs/x.yaml` (any of the five commands with a concrete first
    argument) is one a code block runs: the same command on the same file."""
    run = set()
    for blocks in all_blocks().values():
        for b in blocks:
            if b.lang == "bash" and not b.file:
                for command, _ in command_lines(b):
                    for seg in re.split(r"\s*(?:&&|;)\s*", command):
                        words = [w for w in seg.split() if "=" not in w or w.startswith("-")]
                        if len(words) >= 2 and words[0] in COMMANDS:
                            run.add((words[0], words[1]))
    for doc in DOCS:
        text = open(os.path.join(ROOT, doc), encoding="utf-8").read()
        text = re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)
        for span in re.findall(r"`([^`\n]+)`", text):
            words = span.split()
            if len(words) >= 2 and words[0] in COMMANDS and not PLACEHOLDER.search(words[1]) \
                    and not words[1].startswith("-"):
                assert (words[0], words[1]) in run, f"{doc}: `{span}` is named but never run"


def test_the_readmes_commands_are_the_ones_that_open_it_and_what_ci_runs():
    first = parse_blocks("README.md")[0]
    install, tests = first.text.strip().splitlines()
    assert install.split(" && ")[:3] == ["python3 -m venv .venv", ". .venv/bin/activate", "pip install ."]
    assert install.split(" && ")[3:] == ["optimize configs/flat_earth.yaml",
                                         "verify runs/flat_earth/solution.npz"]
    test_segments = tests.split(" && ")
    assert test_segments[:3] == ["python3 -m venv .venv", ". .venv/bin/activate", "pip install '.[test]'"]
    # CI installs the same extra into a fresh venv and runs the README's test command.
    ci = [line.strip() for line in open(os.path.join(ROOT, ".ci", "run")).read().splitlines()
          if line.strip() and not line.lstrip().startswith("#")]
    assert "python3 -m venv .venv" in ci and ". .venv/bin/activate" in ci
    assert any(re.fullmatch(r"python -m pip install (--quiet )?'\.\[test\]'", line) for line in ci), ci
    assert ci[-1] == test_segments[-1] == "python -m pytest -q"
    quick = parse_blocks("README.md")[1].text.strip()
    assert quick == test_segments[-1] + ' -m "not slow"'
    assert "slow:" in open(os.path.join(ROOT, "pyproject.toml")).read()


def _collected(*args) -> int:
    proc = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    m = re.search(r"(\d+)(?:/\d+)? tests? (?:collected|selected)", proc.stdout)
    assert m, proc.stdout[-2000:] + proc.stderr[-2000:]
    return int(m.group(1))


def test_the_readme_says_how_many_tests_there_are():
    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    counts = [int(n) for n in re.findall(r"\((\d+) tests", text)]
    assert len(counts) == 2, counts
    assert counts == [_collected(), _collected("-m", "not slow")]


def test_the_readme_fits_on_two_screens():
    assert len(open(os.path.join(ROOT, "README.md"), encoding="utf-8").read().splitlines()) <= 150


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    s = re.sub(r"[`*]", "", heading.strip().lower())
    s = re.sub(r"[^\w\- ]", "", s)
    return s.replace(" ", "-")


def _anchors(path: str) -> set:
    text = re.sub(r"^```.*?^```", "", open(path, encoding="utf-8").read(), flags=re.S | re.M)
    return {_slug(h) for h in re.findall(r"^#+ (.+)$", text, flags=re.M)}


def test_every_link_resolves():
    for doc in DOCS:
        path = os.path.join(ROOT, doc)
        text = re.sub(r"^```.*?^```", "", open(path, encoding="utf-8").read(), flags=re.S | re.M)
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"https?://", target):
                continue
            file, _, anchor = target.partition("#")
            dest = os.path.normpath(os.path.join(os.path.dirname(path), file)) if file else path
            assert os.path.exists(dest), f"{doc}: link to {target}: no such file"
            if anchor:
                assert anchor in _anchors(dest), f"{doc}: link to {target}: no such heading"


def test_the_figures_are_the_ones_the_script_makes():
    images = set()
    for doc in DOCS:
        text = open(os.path.join(ROOT, doc), encoding="utf-8").read()
        for target in re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", text):
            path = os.path.normpath(os.path.join(ROOT, os.path.dirname(doc), target))
            assert path.startswith(os.path.join(ROOT, "docs", "figures") + os.sep), target
            assert os.path.getsize(path) < 150_000, f"{target}: not a small PNG"
            images.add(os.path.basename(path))
    assert 0 < len(images) <= 6
    script = open(os.path.join(ROOT, "docs", "make_figures.sh")).read()
    made = set(re.findall(r"docs/figures/([\w.-]+\.png)", script))
    assert made == images == {os.path.basename(p) for p in glob.glob(os.path.join(ROOT, "docs", "figures", "*"))}


def test_the_documents_name_no_module_files():
    """Module paths are the code's business (they move); the user-facing documents name
    configs, example problems and benchmark scripts only (docs/architecture.md is the code's
    own map)."""
    for doc in DOCS:
        if doc == os.path.join("docs", "architecture.md"):
            continue
        text = open(os.path.join(ROOT, doc), encoding="utf-8").read()
        found = re.findall(r"(?<![\w/.])(?:problems|transcription|verify|families|sweeps|core)/[\w/]*\.py\b", text)
        assert not found, f"{doc}: {found}"
