"""The in-tree PEP 517 build backend of graspplan-client (pyproject.toml: backend-path ".").

It needs nothing from PyPI, so `pip install client/python` works offline: the stubs are generated
at build time from the repository's .proto files with protoc and grpc_python_plugin (Debian's
protobuf-compiler and protobuf-compiler-grpc; $PROTOC and $GRPC_PYTHON_PLUGIN override the PATH
lookup), placed in graspplan_client/_proto/ with their imports rewritten to that package (nothing
is installed as a top-level `graspplan` or `grpc`, which would shadow grpcio), and the wheel is
written here with zipfile. The version is the project's: project(graspplan VERSION ...) of the
top CMakeLists.txt, or the PKG-INFO of an sdist (build_sdist, which carries the .proto files).

Hooks: build_wheel, build_sdist, prepare_metadata_for_build_wheel, get_requires_for_build_wheel
and get_requires_for_build_sdist (both: nothing). No build_editable: the stubs exist only in a wheel.
"""
import base64
import hashlib
import io
import os
import re
import shutil
import subprocess
import tarfile
import tempfile
import zipfile

NAME = "graspplan-client"
PACKAGE = "graspplan_client"
HERE = os.path.dirname(os.path.abspath(__file__))
# The .proto files the package carries: (path under the proto root, the module they become in
# graspplan_client._proto, the module protoc names them as).
PROTOS = [
    ("graspplan/v1/grasp_planner.proto", "grasp_planner_pb2", "graspplan.v1.grasp_planner_pb2"),
    ("grpc/health/v1/health.proto", "health_pb2", "grpc.health.v1.health_pb2"),
]
SUMMARY = "Python client of graspd (graspplan.v1 over gRPC): typed calls and the generated stubs"
REQUIRES = ["grpcio>=1.51", "protobuf>=4.21"]  # what Debian 12's protoc 3.21 output runs on
ZIP_TIME = (1980, 1, 1, 0, 0, 0)


class BuildError(Exception):
    pass


def _in_sdist():
    return os.path.isfile(os.path.join(HERE, "PKG-INFO"))


def _proto_root():
    root = os.path.join(HERE, "proto") if _in_sdist() else os.path.normpath(os.path.join(HERE, "..", "..", "proto"))
    missing = [p for p, _, _ in PROTOS if not os.path.isfile(os.path.join(root, p))]
    if missing:
        raise BuildError("graspplan-client: %s not found under %s: build from the graspplan source tree "
                         "(pip install client/python) or from its sdist" % (", ".join(missing), root))
    return root


def _version():
    if _in_sdist():
        text, where = open(os.path.join(HERE, "PKG-INFO"), encoding="utf-8").read(), "PKG-INFO"
        m = re.search(r"^Version: (\S+)$", text, re.M)
    else:
        where = os.path.normpath(os.path.join(HERE, "..", "..", "CMakeLists.txt"))
        if not os.path.isfile(where):
            raise BuildError("graspplan-client: %s not found: the version is the project's; build from "
                             "the graspplan source tree or from its sdist" % where)
        text = open(where, encoding="utf-8").read()
        m = re.search(r"\bproject\(\s*graspplan\s+VERSION\s+([0-9][0-9.]*)", text)
    if not m:
        raise BuildError("graspplan-client: no version in %s" % where)
    return m.group(1)


def _metadata(version):
    lines = ["Metadata-Version: 2.1", "Name: " + NAME, "Version: " + version, "Summary: " + SUMMARY,
             "Requires-Python: >=3.9"]
    lines += ["Requires-Dist: " + r for r in REQUIRES]
    return "\n".join(lines) + "\n"


def _wheel_file():
    return "Wheel-Version: 1.0\nGenerator: graspplan build_backend\nRoot-Is-Purelib: true\nTag: py3-none-any\n"


def _tool(env, name, package):
    path = os.environ.get(env) or shutil.which(name)
    if not path or not os.access(path, os.X_OK):
        raise BuildError("graspplan-client: %s not found (%s): install Debian's %s, or set %s to its path" % (
            name, "$%s=%s is not executable" % (env, os.environ[env]) if os.environ.get(env) else "not on PATH",
            package, env))
    return path


def _rewrite(text, own_module):
    """The generated module with its imports of the other generated modules pointed at
    graspplan_client._proto (only those `from graspplan.v1 import ...` / `from grpc.health.v1
    import ...` lines; `import grpc` stays grpcio's) and its classes' module named as installed."""
    modules = sorted({orig.rsplit(".", 1)[0] for _, _, orig in PROTOS})
    pattern = re.compile(r"^from (%s) import (\w+_pb2)( as \w+)?$" % "|".join(re.escape(m) for m in modules), re.M)
    text = pattern.sub(lambda m: "from %s._proto import %s%s" % (PACKAGE, m.group(2), m.group(3) or ""), text)
    for _, module, orig in PROTOS:
        text = text.replace("(DESCRIPTOR, '%s', globals())" % orig, "(DESCRIPTOR, '%s._proto.%s', globals())" % (
            PACKAGE, module))
    # Nothing may still name the generated modules by their protoc location.
    leftover = re.findall(r"^(?:from|import) (?:graspplan\.|grpc\.)\S*.*$", text, re.M)
    leftover += [orig for _, _, orig in PROTOS if "'%s'" % orig in text]
    if leftover:
        raise BuildError("graspplan-client: %s: imports not rewritten: %s" % (own_module, leftover))
    return text


def _generate():
    """{path in the wheel: bytes} of the generated stubs."""
    protoc = _tool("PROTOC", "protoc", "protobuf-compiler")
    plugin = _tool("GRPC_PYTHON_PLUGIN", "grpc_python_plugin", "protobuf-compiler-grpc")
    root = _proto_root()
    files = {}
    with tempfile.TemporaryDirectory(prefix="graspplan-client-") as out:
        args = [protoc, "-I", root, "--python_out=" + out, "--grpc_python_out=" + out,
                "--plugin=protoc-gen-grpc_python=" + plugin] + [p for p, _, _ in PROTOS]
        r = subprocess.run(args, capture_output=True, text=True)
        if r.returncode != 0:
            raise BuildError("graspplan-client: %s failed (%d): %s" % (" ".join(args), r.returncode, r.stderr.strip()))
        for proto, module, _ in PROTOS:
            stem = os.path.join(out, proto[:-len(".proto")])
            for suffix in ("", "_grpc"):
                text = open(stem + "_pb2%s.py" % suffix, encoding="utf-8").read()
                name = module + suffix
                files["%s/_proto/%s.py" % (PACKAGE, name)] = _rewrite(text, name).encode()
    files["%s/_proto/__init__.py" % PACKAGE] = (
        b'"""Generated at build time by protoc from graspplan.v1 and grpc.health.v1 (do not edit)."""\n')
    return files


def _sources():
    """{path: bytes} of the hand-written package files."""
    files = {}
    top = os.path.join(HERE, PACKAGE)
    for dirpath, dirnames, filenames in os.walk(top):
        dirnames[:] = sorted(d for d in dirnames if d not in ("__pycache__", "_proto"))
        for f in sorted(filenames):
            if f.endswith(".py") or f == "py.typed":
                path = os.path.join(dirpath, f)
                files[os.path.relpath(path, HERE).replace(os.sep, "/")] = open(path, "rb").read()
    return files


def _record_line(path, data):
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return "%s,sha256=%s,%d" % (path, digest, len(data))


def _dist_info(version):
    return "%s-%s.dist-info" % (PACKAGE, version)


def get_requires_for_build_wheel(config_settings=None):
    return []


def get_requires_for_build_sdist(config_settings=None):
    return []


def prepare_metadata_for_build_wheel(metadata_directory, config_settings=None):
    version = _version()
    d = os.path.join(metadata_directory, _dist_info(version))
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, "METADATA"), "w", encoding="utf-8") as f:
        f.write(_metadata(version))
    with open(os.path.join(d, "WHEEL"), "w", encoding="utf-8") as f:
        f.write(_wheel_file())
    return _dist_info(version)


def build_wheel(wheel_directory, config_settings=None, metadata_directory=None):
    version = _version()
    files = _sources()
    files.update(_generate())
    files["%s/_version.py" % PACKAGE] = ('__version__ = "%s"\n' % version).encode()
    info = _dist_info(version)
    files[info + "/METADATA"] = _metadata(version).encode()
    files[info + "/WHEEL"] = _wheel_file().encode()
    files[info + "/top_level.txt"] = (PACKAGE + "\n").encode()
    record = [_record_line(p, data) for p, data in sorted(files.items())] + [info + "/RECORD,,"]
    files[info + "/RECORD"] = ("\n".join(record) + "\n").encode()
    name = "%s-%s-py3-none-any.whl" % (PACKAGE, version)
    # The package first, the .dist-info last (RECORD at its end), as the wheel spec recommends.
    order = sorted(p for p in files if not p.startswith(info)) + [info + f for f in (
        "/METADATA", "/WHEEL", "/top_level.txt", "/RECORD")]
    with zipfile.ZipFile(os.path.join(wheel_directory, name), "w", zipfile.ZIP_DEFLATED) as z:
        for p in order:
            zi = zipfile.ZipInfo(p, ZIP_TIME)
            zi.external_attr = 0o644 << 16
            zi.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(zi, files[p])
    return name


def build_sdist(sdist_directory, config_settings=None):
    """The package's sources with the .proto files (proto/) and PKG-INFO (its version), so that a
    wheel builds from it alone."""
    version = _version()
    root = _proto_root()
    files = {p: data for p, data in _sources().items()}
    for f in ("pyproject.toml", "build_backend.py"):
        files[f] = open(os.path.join(HERE, f), "rb").read()
    for proto, _, _ in PROTOS:
        files["proto/" + proto] = open(os.path.join(root, proto), "rb").read()
    files["PKG-INFO"] = _metadata(version).encode()
    base = "%s-%s" % (PACKAGE, version)
    name = base + ".tar.gz"
    with tarfile.open(os.path.join(sdist_directory, name), "w:gz", format=tarfile.PAX_FORMAT) as t:
        for p in sorted(files):
            ti = tarfile.TarInfo(base + "/" + p)
            ti.size, ti.mode, ti.mtime = len(files[p]), 0o644, 315532800
            t.addfile(ti, io.BytesIO(files[p]))
    return name
