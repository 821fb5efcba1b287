#!/usr/bin/env python3
"""The READMEs name only files that exist.

Every README.md of the repository (build directories and .git aside): each relative link target
`](path)` (its #anchor dropped) and each word of a backticked span that looks like a repository path
(it contains a `/` and ends in a file extension or a `/`, e.g. `core/src/planner.cc`, `deploy/`) must
exist relative to the repository root or to the README's folder. `{a,b}` in a path stands for each
of a and b, `*` for any name (at least one must match). Fenced code blocks (commands and their
output) are not read.

    /usr/bin/python3 tests/readme_paths_test.py <repository>
"""

import glob
import os
import re
import sys

# Paths that are not the repository's files, each with why. Kept short: a stale path must not hide
# behind them.
NOT_IN_REPOSITORY = (
    "build/",      # the build directories (tests/run.sh: build/, and the sanitizer and fuzzing
    "build-",      # builds beside it, build-asan/, build-tsan/, build-fuzz/)
    "../shared/",  # the shared data folder beside the clone (tests/README.md: test data)
    "include/",    # the install tree (cmake --install): include/grasp/, include/graspplan/
    "share/",      # the install tree: share/graspplan/proto
)
# The installed headers as a client includes them (client/README.md, the installed package).
INSTALLED_INCLUDES = {"grasp/*.h", "graspplan/v1/*.pb.h", "graspplan/grasp_client.h"}
# A file extension: a dot and 1 to 6 letters or digits at the end (after an optional `:line`).
EXTENSION = re.compile(r"\.[A-Za-z][A-Za-z0-9]{0,5}$")
LINK = re.compile(r"\]\(([^)\s]+)\)")
SPAN = re.compile(r"`([^`\n]+)`")
FENCE = re.compile(r"^\s*(```|~~~)")


def readmes(root):
    for folder, dirs, files in os.walk(root):
        rel = os.path.relpath(folder, root)
        dirs[:] = [d for d in dirs if not d.startswith(".") and not d.startswith("build") and d != "node_modules"
                   and not (rel == "." and d == "shared")]
        if "README.md" in files:
            yield os.path.join(folder, "README.md")


def prose_lines(text):
    """The README's lines outside fenced code blocks, with their numbers."""
    fenced = False
    for number, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            yield number, line


def expand(path):
    """`a.{h,cc}` → a.h, a.cc (one brace group is all the READMEs use)."""
    m = re.search(r"\{([^{}]*)\}", path)
    if not m:
        return [path]
    return [path[:m.start()] + part + path[m.end():] for part in m.group(1).split(",")]


def looks_like_path(word):
    if "/" not in word or "://" in word or word.startswith(("/", "~", "$", "-", "@")):
        return False
    if any(c in word for c in "<>=|\"'()[];,") and "{" not in word:
        return False
    return word.endswith("/") or EXTENSION.search(re.sub(r":\d+(-\d+)?$", "", word)) is not None


def exists(path, bases):
    path = re.sub(r":\d+(-\d+)?$", "", path)  # file.cc:120
    for candidate in expand(path):
        for base in bases:
            full = os.path.normpath(os.path.join(base, candidate))
            if ("*" in candidate and glob.glob(full)) or os.path.exists(full):
                break
        else:
            return False
    return True


def candidates(line):
    for m in LINK.finditer(line):
        target = m.group(1).split("#", 1)[0]
        if target and not re.match(r"^[a-z]+:", target):
            yield "link", target
    for m in SPAN.finditer(line):
        for word in m.group(1).split():
            word = word.rstrip(".,:;)")
            if looks_like_path(word):
                yield "path", word


def main():
    root = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), ".."))
    missing, checked, files = [], 0, 0
    for readme in sorted(readmes(root)):
        files += 1
        folder = os.path.dirname(readme)
        rel = os.path.relpath(readme, root)
        with open(readme, encoding="utf-8") as f:
            text = f.read()
        for number, line in prose_lines(text):
            for kind, path in candidates(line):
                checked += 1
                bases = [folder] if kind == "link" else [root, folder]
                if exists(path, bases):
                    continue
                if kind == "path" and (path.startswith(NOT_IN_REPOSITORY) or path in INSTALLED_INCLUDES):
                    continue
                missing.append(f"{rel}:{number}: {kind} {path}")
    if files < 5:
        print(f"FAIL only {files} READMEs under {root}: is it the repository?")
        return 1
    for m in missing:
        print("FAIL", m)
    print(f"{'FAIL' if missing else 'ok  '} {files} READMEs, {checked} paths named, {len(missing)} missing")
    return 1 if missing else 0


if __name__ == "__main__":
    sys.exit(main())
