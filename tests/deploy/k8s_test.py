#!/usr/bin/python3
"""Checks the Kubernetes manifests in deploy/k8s as rendered by `kubectl kustomize`.

Usage: k8s_test.py GRASPD GRASPCTL [--k8s-dir DIR]

Renders the base (deploy/k8s) and the TLS overlay (in a temporary copy, with throwaway
certificates and tokens made by openssl), checks the objects (names, selectors, probes, security
context, resources against --max-concurrent-solves, the drain budget, the hands ConfigMap), then
starts the real graspd with the Deployment's own arguments and the rendered ConfigMap/Secrets laid
out as kubelet projects them, and checks that it serves the hands (and, with TLS, that the exec
probes pass and tokens are required).

Exit 0 when everything holds, 77 (skip) without kubectl, 1 on any failure.
"""

import base64
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request

import yaml

SKIP = 77
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
SELF_LABELS = {"app.kubernetes.io/name": "graspd", "app.kubernetes.io/component": "server"}

failures = []


def check(cond, what):
    if not cond:
        failures.append(what)
        print("FAIL: " + what, flush=True)
    return bool(cond)


def die(what):
    print("FAIL: " + what, flush=True)
    sys.exit(1)


def render(directory):
    r = subprocess.run(["kubectl", "kustomize", directory], capture_output=True, text=True, timeout=120)
    if r.returncode != 0:
        die("kubectl kustomize %s: exit %d\n%s" % (directory, r.returncode, r.stderr))
    return [d for d in yaml.safe_load_all(r.stdout) if d]


def by_kind(objs, kind):
    return [o for o in objs if o.get("kind") == kind]


def one(objs, kind, name=None, prefix=None):
    """The single object of this kind named `name` (or whose name starts with `prefix`-)."""
    found = [o for o in by_kind(objs, kind)
             if (name is not None and o["metadata"]["name"] == name) or
             (prefix is not None and (o["metadata"]["name"] == prefix or
                                      o["metadata"]["name"].startswith(prefix + "-")))]
    check(len(found) == 1, "exactly one %s %s, found %d" % (kind, name or prefix + "[-hash]", len(found)))
    return found[0] if found else None


def parse_args(args):
    """graspd/graspctl arguments as [(flag, value or None)]; accepts --flag=value and --flag value."""
    out, i = [], 0
    while i < len(args):
        a = args[i]
        if a.startswith("--") and "=" in a:
            f, v = a.split("=", 1)
            out.append((f, v))
        elif a.startswith("--") and i + 1 < len(args) and not args[i + 1].startswith("--"):
            out.append((a, args[i + 1]))
            i += 1
        else:
            out.append((a, None))
        i += 1
    return out


def flag(pairs, name, default=None):
    values = [v for f, v in pairs if f == name]
    check(len(values) <= 1, "graspd flag %s given %d times" % (name, len(values)))
    return values[0] if values else default


def cpu_cores(q):
    q = str(q)
    return float(q[:-1]) / 1000.0 if q.endswith("m") else float(q)


def mem_bytes(q):
    q = str(q)
    units = {"Ki": 1 << 10, "Mi": 1 << 20, "Gi": 1 << 30, "k": 1000, "M": 1000 ** 2, "G": 1000 ** 3}
    for u, m in units.items():
        if q.endswith(u):
            return float(q[:-len(u)]) * m
    return float(q)


def matches(selector, labels):
    return bool(selector) and all(labels.get(k) == v for k, v in selector.items())


def host_port(addr):
    host, _, port = addr.rpartition(":")
    return host, int(port)


def check_manifests(objs, tls):
    """Static checks; returns (deployment, container, parsed args)."""
    tag = "[tls] " if tls else ""
    dep = one(objs, "Deployment", "graspd")
    svc = one(objs, "Service", "graspd")
    headless = one(objs, "Service", "graspd-headless")
    hpa = one(objs, "HorizontalPodAutoscaler", "graspd")
    pdb = one(objs, "PodDisruptionBudget", "graspd")
    sa = one(objs, "ServiceAccount", "graspd")
    hands_cm = one(objs, "ConfigMap", prefix="graspd-hands")
    if None in (dep, svc, headless, hpa, pdb, sa, hands_cm):
        die(tag + "objects missing; cannot go on")

    # Versions.
    check(dep["apiVersion"] == "apps/v1", tag + "Deployment apiVersion apps/v1")
    check(hpa["apiVersion"] == "autoscaling/v2", tag + "HPA apiVersion autoscaling/v2, got " + hpa["apiVersion"])
    check(pdb["apiVersion"] == "policy/v1", tag + "PDB apiVersion policy/v1, got " + pdb["apiVersion"])

    # Selectors and labels line up.
    spec = dep["spec"]
    sel = spec["selector"].get("matchLabels", {})
    pod_labels = spec["template"]["metadata"].get("labels", {})
    check(sel and not spec["selector"].get("matchExpressions"), tag + "Deployment selects by matchLabels only")
    check(matches(sel, pod_labels), tag + "Deployment selector %s matches its pod labels %s" % (sel, pod_labels))
    check(matches(SELF_LABELS, pod_labels), tag + "pod labels carry %s" % SELF_LABELS)
    for s in (svc, headless):
        check(s["spec"].get("selector") == sel,
              tag + "Service %s selector %s == Deployment selector %s" % (s["metadata"]["name"], s["spec"].get("selector"), sel))
    check(pdb["spec"]["selector"].get("matchLabels") == sel, tag + "PDB selector == Deployment selector")
    ref = hpa["spec"]["scaleTargetRef"]
    check(ref.get("kind") == "Deployment" and ref.get("name") == "graspd" and ref.get("apiVersion") == "apps/v1",
          tag + "HPA targets apps/v1 Deployment graspd, got %s" % ref)

    # Replicas, HPA, PDB.
    replicas = spec.get("replicas", 1)
    check(replicas in (2, 3), tag + "Deployment replicas 2 or 3, got %s" % replicas)
    hs = hpa["spec"]
    check(hs.get("minReplicas") == replicas, tag + "HPA minReplicas %s == replicas %s" % (hs.get("minReplicas"), replicas))
    check(hs.get("maxReplicas", 0) > hs.get("minReplicas", 0) and hs.get("maxReplicas", 0) <= 100,
          tag + "HPA maxReplicas sensible (> min, <= 100): %s" % hs.get("maxReplicas"))
    cpu_metrics = [m for m in hs.get("metrics", []) if m.get("type") == "Resource" and m["resource"]["name"] == "cpu"]
    check(len(cpu_metrics) == 1 and cpu_metrics[0]["resource"]["target"]["type"] == "Utilization" and
          0 < cpu_metrics[0]["resource"]["target"]["averageUtilization"] <= 90,
          tag + "HPA on CPU Utilization (0, 90] %%: %s" % cpu_metrics)
    down = hs.get("behavior", {}).get("scaleDown", {})
    check(down.get("stabilizationWindowSeconds", 0) >= 60, tag + "HPA scale-down stabilization >= 60 s: %s" % down)
    ps = pdb["spec"]
    if "maxUnavailable" in ps:
        check(ps["maxUnavailable"] == 1, tag + "PDB maxUnavailable 1: %s" % ps["maxUnavailable"])
    else:
        check(isinstance(ps.get("minAvailable"), int) and 1 <= ps["minAvailable"] < replicas,
              tag + "PDB minAvailable in [1, replicas): %s" % ps.get("minAvailable"))

    # Pod spec.
    pod = spec["template"]["spec"]
    check(pod.get("automountServiceAccountToken") is False, tag + "pod automountServiceAccountToken false")
    check(pod.get("serviceAccountName") == "graspd" and sa.get("automountServiceAccountToken") is False,
          tag + "pod uses ServiceAccount graspd, which mounts no token")
    containers = [c for c in pod["containers"] if c["name"] == "graspd"]
    if not check(len(containers) == 1, tag + "one container named graspd"):
        die(tag + "no graspd container")
    c = containers[0]
    check("command" not in c, tag + "container keeps the image's ENTRYPOINT (args only)")
    check("graspd" in c.get("image", ""), tag + "image is graspd: %s" % c.get("image"))
    args = parse_args(c.get("args", []))
    ann = spec["template"]["metadata"].get("annotations", {})

    # Ports.
    ports = {p.get("name"): p for p in c.get("ports", [])}
    check(ports.get("grpc", {}).get("containerPort") == 50051, tag + "container port grpc 50051")
    check(ports.get("metrics", {}).get("containerPort") == 9464, tag + "container port metrics 9464")
    check(host_port(flag(args, "--listen", "0.0.0.0:50051"))[1] == 50051, tag + "--listen on port 50051")
    metrics_listen = flag(args, "--metrics-listen")
    check(metrics_listen is not None and host_port(metrics_listen) == ("0.0.0.0", 9464),
          tag + "--metrics-listen 0.0.0.0:9464: %s" % metrics_listen)
    check(ann.get("prometheus.io/scrape") == "true" and ann.get("prometheus.io/port") == "9464" and
          ann.get("prometheus.io/path", "/metrics") == "/metrics", tag + "prometheus scrape annotations: %s" % ann)

    # Probes.
    for name in ("livenessProbe", "readinessProbe", "startupProbe"):
        p = c.get(name)
        if name != "startupProbe" or p is not None:
            check(p is not None, tag + name + " set")
        if p is None:
            continue
        if not tls:
            check(p.get("grpc", {}).get("port") == 50051 and set(p) & {"exec", "httpGet", "tcpSocket"} == set(),
                  tag + "%s is a native gRPC probe on 50051: %s" % (name, p))
            if name == "readinessProbe":
                check(p["grpc"].get("service", "") in ("", "graspplan.v1.GraspPlannerService"),
                      tag + "readiness checks '' or graspplan.v1.GraspPlannerService")
        else:
            cmd = p.get("exec", {}).get("command", [])
            pargs = parse_args(cmd[1:])
            check("grpc" not in p and cmd[:1] == ["graspctl"] and cmd[-1] == "health",
                  tag + "%s is an exec probe `graspctl ... health` (no native gRPC, which is plaintext): %s" % (name, p))
            check(flag(pargs, "--server") == "127.0.0.1:50051" and flag(pargs, "--tls-ca") is not None,
                  tag + "%s checks 127.0.0.1:50051 over TLS with --tls-ca: %s" % (name, cmd))
            t = flag(pargs, "--timeout")
            check(t is not None and float(t) < p.get("timeoutSeconds", 1),
                  tag + "%s graspctl --timeout %s below timeoutSeconds %s" % (name, t, p.get("timeoutSeconds", 1)))
    live = c.get("livenessProbe") or {}
    check(live.get("failureThreshold", 3) * live.get("periodSeconds", 10) >= 20,
          tag + "liveness gives a wedged pod >= 20 s (not killed mid-drain)")

    # Security context (container settings override the pod's).
    psc, csc = pod.get("securityContext", {}), c.get("securityContext", {})

    def eff(key):
        return csc.get(key, psc.get(key))
    check(eff("runAsNonRoot") is True, tag + "runAsNonRoot true")
    check(eff("runAsUser") == 10001 and eff("runAsGroup") == 10001, tag + "runAsUser/Group 10001")
    check(csc.get("readOnlyRootFilesystem") is True, tag + "readOnlyRootFilesystem true")
    check(csc.get("allowPrivilegeEscalation") is False, tag + "allowPrivilegeEscalation false")
    check(csc.get("privileged") is not True, tag + "not privileged")
    check("ALL" in csc.get("capabilities", {}).get("drop", []) and not csc.get("capabilities", {}).get("add"),
          tag + "capabilities drop ALL, add none")
    check((eff("seccompProfile") or {}).get("type") == "RuntimeDefault", tag + "seccompProfile RuntimeDefault")

    # Resources: CPU limit (cores) == solve slots.
    res = c.get("resources", {})
    req, lim = res.get("requests", {}), res.get("limits", {})
    ok = check(all(k in req and k in lim for k in ("cpu", "memory")), tag + "cpu and memory requests and limits set")
    slots = flag(args, "--max-concurrent-solves")
    check(slots is not None, tag + "--max-concurrent-solves passed (the default counts the node's cores)")
    if ok and slots is not None:
        check(cpu_cores(lim["cpu"]) == float(int(slots)),
              tag + "CPU limit %s cores == --max-concurrent-solves %s" % (lim["cpu"], slots))
        check(cpu_cores(req["cpu"]) <= cpu_cores(lim["cpu"]), tag + "CPU request <= limit")
        check(mem_bytes(req["memory"]) <= mem_bytes(lim["memory"]), tag + "memory request <= limit")
        check(mem_bytes(lim["memory"]) >= 64 * (1 << 20), tag + "memory limit >= 64Mi (graspd idles at ~22 MiB)")

    # Drain budget: terminationGracePeriodSeconds > preStop sleep + --shutdown-grace.
    grace = float(flag(args, "--shutdown-grace", "10"))
    pre = c.get("lifecycle", {}).get("preStop")
    pre_s = 0.0
    if pre is not None:
        cmd = pre.get("exec", {}).get("command", [])
        if cmd and os.path.basename(cmd[0]) == "sleep" and len(cmd) == 2:
            pre_s = float(cmd[1])
        elif "sleep" in pre:
            pre_s = float(pre["sleep"]["seconds"])
        else:
            check(False, tag + "preStop is an exec sleep: %s" % pre)
    tgp = pod.get("terminationGracePeriodSeconds", 30)
    check(tgp > grace + pre_s, tag + "terminationGracePeriodSeconds %s > preStop %s + --shutdown-grace %s" % (tgp, pre_s, grace))

    # Spread over nodes.
    spread = pod.get("topologySpreadConstraints", [])
    anti = pod.get("affinity", {}).get("podAntiAffinity", {})
    by_host = [t for t in spread if t.get("topologyKey") == "kubernetes.io/hostname"]
    check(by_host or anti, tag + "topologySpreadConstraints or pod anti-affinity across nodes")
    for t in spread:
        check(matches(t.get("labelSelector", {}).get("matchLabels", {}), pod_labels),
              tag + "spread constraint %s selects the pods" % t.get("topologyKey"))

    # The hands ConfigMap, mounted at --hands-dir.
    hands_dir = flag(args, "--hands-dir")
    volumes = {v["name"]: v for v in pod.get("volumes", [])}
    mounts = [m for m in c.get("volumeMounts", []) if m.get("mountPath") == hands_dir]
    if check(hands_dir and len(mounts) == 1, tag + "a volume mounted at --hands-dir %s" % hands_dir):
        m = mounts[0]
        v = volumes.get(m["name"], {})
        check(v.get("configMap", {}).get("name") == hands_cm["metadata"]["name"],
              tag + "the volume at --hands-dir is ConfigMap %s: %s" % (hands_cm["metadata"]["name"], v))
        check(m.get("readOnly") is True and "subPath" not in m, tag + "hands mounted read-only, whole (no subPath)")
        check("items" not in v.get("configMap", {}), tag + "hands volume projects every key")
    files = dict(hands_cm.get("data", {}))
    manifests = [k for k in files if k.endswith(".hand.json")]
    check(manifests, tag + "the hands ConfigMap holds a *.hand.json")
    ids = []
    for k in manifests:
        try:
            d = json.loads(files[k])
        except ValueError as e:
            check(False, tag + "%s is JSON: %s" % (k, e))
            continue
        ids.append(d.get("id"))
        check(d.get("id") and d["id"] != "bh3", tag + "%s has its own id (not the built-in bh3): %s" % (k, d.get("id")))
        u = d.get("urdf_file", "")
        check(u and "/" not in u and u in files,
              tag + "%s urdf_file %r is another key of the ConfigMap" % (k, u))
        check(d.get("fingers"), tag + "%s has fingers" % k)

    # Services.
    sp = {p["name"]: p for p in svc["spec"].get("ports", [])}
    check(svc["spec"].get("type", "ClusterIP") == "ClusterIP", tag + "Service graspd is ClusterIP")
    check(svc["spec"].get("clusterIP") != "None", tag + "Service graspd is not headless")
    g = sp.get("grpc", {})
    check(g.get("port") == 50051 and g.get("targetPort") in ("grpc", 50051) and g.get("appProtocol") == "grpc",
          tag + "Service graspd port grpc 50051 -> grpc, appProtocol grpc: %s" % g)
    check(set(sp) == {"grpc"}, tag + "Service graspd carries gRPC only (no metrics port for clients): %s" % sorted(sp))
    hp = {p["name"]: p for p in headless["spec"].get("ports", [])}
    check(set(hp) == {"grpc"}, tag + "Service graspd-headless carries gRPC only: %s" % sorted(hp))
    # The metrics port: its own Service, reached only by the scraper (NetworkPolicy).
    msvc = one(objs, "Service", "graspd-metrics")
    if check(msvc is not None, tag + "Service graspd-metrics"):
        mp = {p["name"]: p for p in msvc["spec"].get("ports", [])}
        check(set(mp) == {"metrics"} and mp["metrics"].get("port") == 9464 and
              mp["metrics"].get("targetPort") in ("metrics", 9464), tag + "graspd-metrics: port metrics 9464 only: %s" % mp)
        check(msvc["spec"].get("selector") == sel, tag + "graspd-metrics selects the Deployment's pods")
        check(msvc["metadata"].get("labels", {}).get("app.kubernetes.io/component") == "metrics",
              tag + "graspd-metrics labelled component=metrics (what a ServiceMonitor selects)")
    netpol = one(objs, "NetworkPolicy", "graspd")
    if check(netpol is not None, tag + "NetworkPolicy graspd"):
        ns = netpol["spec"]
        check(matches(ns.get("podSelector", {}).get("matchLabels", {}), pod_labels) and
              ns.get("podSelector", {}).get("matchLabels"), tag + "NetworkPolicy selects graspd's pods")
        check("Ingress" in ns.get("policyTypes", []), tag + "NetworkPolicy restricts ingress")
        open_ports, scraper_ports = set(), set()
        for rule in ns.get("ingress", []):
            ports = {p.get("port") for p in rule.get("ports", [])} or {"every port"}
            sources = rule.get("from")
            if not sources:
                open_ports |= ports
            elif all(f.get("podSelector", {}).get("matchLabels", {}).get("app.kubernetes.io/name") == "prometheus"
                     for f in sources):
                scraper_ports |= ports
            else:
                open_ports |= ports  # some other source: counted as open
        check(open_ports == {"grpc"}, tag + "NetworkPolicy: anyone may reach grpc and nothing else: %s" % open_ports)
        check(scraper_ports == {"metrics"}, tag + "NetworkPolicy: the scraper (app.kubernetes.io/name=prometheus) "
                                                  "reaches metrics: %s" % scraper_ports)
    check(headless["spec"].get("clusterIP") == "None", tag + "graspd-headless has clusterIP None")
    check(headless["spec"].get("publishNotReadyAddresses", False) is False, tag + "graspd-headless publishes ready pods only")
    check(hp.get("grpc", {}).get("port") == 50051 and hp["grpc"].get("targetPort") in ("grpc", 50051),
          tag + "graspd-headless port grpc 50051")
    return dep, c, args, ids


def project_volumes(objs, pod, container, into):
    """Lays every ConfigMap/Secret volume of the container out under `into` the way kubelet does
    (timestamped dir, ..data symlink, one symlink per key); returns {mountPath: local dir}."""
    volumes = {v["name"]: v for v in pod.get("volumes", [])}
    mapping = {}
    for m in container.get("volumeMounts", []):
        v = volumes[m["name"]]
        if "configMap" in v:
            src = [o for o in by_kind(objs, "ConfigMap") if o["metadata"]["name"] == v["configMap"]["name"]]
            if not check(len(src) == 1, "ConfigMap %s of volume %s rendered" % (v["configMap"]["name"], m["name"])):
                continue
            data = {k: s.encode() for k, s in src[0].get("data", {}).items()}
            data.update({k: base64.b64decode(s) for k, s in src[0].get("binaryData", {}).items()})
        elif "secret" in v:
            src = [o for o in by_kind(objs, "Secret") if o["metadata"]["name"] == v["secret"]["secretName"]]
            if not check(len(src) == 1, "Secret %s of volume %s rendered" % (v["secret"]["secretName"], m["name"])):
                continue
            data = {k: base64.b64decode(s) for k, s in src[0].get("data", {}).items()}
            data.update({k: s.encode() for k, s in src[0].get("stringData", {}).items()})
        else:
            continue
        local = os.path.join(into, m["name"])
        stamp = os.path.join(local, "..2024_01_01_00_00_00.000000001")
        os.makedirs(stamp)
        for k, b in data.items():
            with open(os.path.join(stamp, k), "wb") as f:
                f.write(b)
        os.symlink(os.path.basename(stamp), os.path.join(local, "..data"))
        for k in data:
            os.symlink(os.path.join("..data", k), os.path.join(local, k))
        mapping[m["mountPath"]] = local
    return mapping


def remap(value, mapping):
    for mount, local in mapping.items():
        if value == mount or value.startswith(mount + "/"):
            return local + value[len(mount):]
    return value


def remap_arg(arg, mapping):
    """remap() for a command-line word: a path, or --flag=path."""
    if arg.startswith("--") and "=" in arg:
        f, v = arg.split("=", 1)
        return f + "=" + remap(v, mapping)
    return remap(arg, mapping)


class Graspd:
    """graspd with the Deployment's arguments, local paths and a loopback listener."""

    def __init__(self, graspd, args, mapping, tmp):
        self.port_file = os.path.join(tmp, "port")
        metrics_port_file = os.path.join(tmp, "metrics-port")
        self.log_path = os.path.join(tmp, "graspd.log")
        self.metrics_port = None
        argv = [graspd]
        for f, v in args:
            if f in ("--listen", "--port-file"):
                continue
            if f == "--metrics-listen":
                v = "127.0.0.1:0"
                argv.append("--metrics-port-file=" + metrics_port_file)
            argv.append(f if v is None else "%s=%s" % (f, remap(v, mapping)))
        argv += ["--listen=127.0.0.1:0", "--port-file=" + self.port_file]
        self.argv = argv
        print("starting: " + " ".join(argv), flush=True)
        self.log = open(self.log_path, "w")
        self.proc = subprocess.Popen(argv, stdout=self.log, stderr=subprocess.STDOUT)
        self.port = None
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and self.proc.poll() is None:
            if os.path.exists(self.port_file) and open(self.port_file).read().strip():
                self.port = int(open(self.port_file).read().strip())
                if os.path.exists(metrics_port_file):  # written before the port file
                    self.metrics_port = int(open(metrics_port_file).read().strip())
                break
            time.sleep(0.05)
        if self.port is None:
            self.fail("graspd did not start serving within 20 s (exit %s)" % self.proc.poll())

    def fail(self, what):
        self.kill()
        self.log.close()
        print(open(self.log_path).read()[-4000:])
        die(what)

    def stop(self, within):
        """SIGTERM, as kubelet does after the preStop; graspd must drain and exit 0."""
        self.proc.send_signal(signal.SIGTERM)
        try:
            rc = self.proc.wait(timeout=within)
        except subprocess.TimeoutExpired:
            rc = "still running after %.0f s" % within
        check(rc == 0, "graspd exits 0 on SIGTERM within %.0f s: %s" % (within, rc))

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)


def run(argv, what, expect=0, timeout=30):
    r = subprocess.run(argv, capture_output=True, text=True, timeout=timeout)
    ok = check(r.returncode == expect if isinstance(expect, int) else expect(r.returncode),
               "%s: exit %d (%s)\n  %s\n  %s" % (what, r.returncode, " ".join(argv), r.stdout[-1500:], r.stderr[-1500:]))
    return r, ok


def listed_ids(stdout):
    try:
        return sorted(h["id"] for h in json.loads(stdout)["hands"])
    except (ValueError, KeyError, TypeError):
        return []


def serve_check(objs, graspd, graspctl, tls, tmp, k8s):
    tag = "[tls] " if tls else ""
    dep, c, args, ids = check_manifests(objs, tls)
    pod = dep["spec"]["template"]["spec"]
    mapping = project_volumes(objs, pod, c, os.path.join(tmp, "volumes"))
    server = Graspd(graspd, args, mapping, tmp)
    try:
        addr = "127.0.0.1:%d" % server.port
        if not tls:
            client = [graspctl, "--server=" + addr, "--timeout=5"]
            run(client + ["health"], tag + "graspctl health (SERVING)")
        else:
            # Every exec probe, as kubelet runs it (graspctl from the image, paths in the pod).
            for name in ("startupProbe", "readinessProbe", "livenessProbe"):
                cmd = c[name]["exec"]["command"]
                probe = [graspctl] + [remap_arg(a, mapping).replace("127.0.0.1:50051", addr) for a in cmd[1:]]
                run(probe, tag + name + " exec command passes")
            pargs = parse_args(c["readinessProbe"]["exec"]["command"][1:])
            client = [graspctl, "--server=" + addr, "--timeout=5",
                      "--tls-ca=" + remap(flag(pargs, "--tls-ca"), mapping),
                      "--tls-server-name=" + flag(pargs, "--tls-server-name", "graspd")]
            tokens = remap(flag(args, "--auth-tokens"), mapping)
            token_file = os.path.join(tmp, "my-token")
            with open(tokens) as f, open(token_file, "w") as out:
                out.write([ln.strip() for ln in f if ln.strip() and not ln.startswith("#")][0] + "\n")
            run([graspctl, "--server=" + addr, "--timeout=5", "health"], tag + "plaintext client refused",
                expect=lambda rc: rc != 0)
            r, _ = run(client + ["hands"], tag + "ListHands without a token is refused", expect=3)
            check("UNAUTHENTICATED" in r.stderr, tag + "... with UNAUTHENTICATED: " + r.stderr.strip())
            client.append("--token-file=" + token_file)
        r, ok = run(client + ["hands"], tag + "graspctl hands")
        got = listed_ids(r.stdout)
        check(ok and all(i in got for i in ids) and "bh3" in got,
              tag + "ListHands lists the ConfigMap's hands %s and bh3: %s" % (ids, got))
        # A plan on each example request for a ConfigMap hand must be OPTIMAL (graspctl exit 0).
        examples = os.path.join(k8s, "examples")
        for name in sorted(os.listdir(examples)) if os.path.isdir(examples) else []:
            if name.endswith(".request.json"):
                r, ok = run(client + ["plan", os.path.join(examples, name)], tag + "plan " + name + " is OPTIMAL")
                if ok:
                    check(json.loads(r.stdout).get("status") == "PLAN_STATUS_OPTIMAL", tag + name + " PLAN_STATUS_OPTIMAL")
        check(server.metrics_port is not None, tag + "graspd serves metrics (--metrics-listen in the Deployment)")
        if server.metrics_port is not None:
            try:
                with urllib.request.urlopen("http://127.0.0.1:%d/metrics" % server.metrics_port, timeout=5) as resp:
                    body = resp.read().decode(errors="replace")
                check(resp.status == 200 and "# TYPE graspd_rpcs_total counter" in body,
                      tag + "/metrics answers Prometheus text")
                # The example plans above, counted by the replica that answered them.
                plans = len([n for n in os.listdir(examples) if n.endswith(".request.json")])
                check(re.search(r'^graspd_plans_total\{hand="tri3",status="PLAN_STATUS_OPTIMAL"\} %d$' % plans,
                                body, re.M) is not None,
                      tag + "/metrics counts the %d OPTIMAL tri3 plan(s)" % plans)
            except OSError as e:
                check(False, tag + "/metrics answers: %s" % e)
        server.stop(float(flag(args, "--shutdown-grace", "10")) + 10)
    finally:
        server.kill()
        server.log.close()
        if failures:
            print("--- graspd log (%s) ---\n%s" % (tag or "base", open(server.log_path).read()[-4000:]))


def make_tls_inputs(directory):
    """Throwaway CA, server certificate (SANs graspd, graspd-headless, localhost, 127.0.0.1) and token."""
    def ossl(*a):
        r = subprocess.run(["openssl"] + list(a), capture_output=True, text=True, timeout=60, cwd=directory)
        if r.returncode != 0:
            die("openssl %s: %s" % (" ".join(a), r.stderr))
    ext = os.path.join(directory, "san.ext")
    with open(ext, "w") as f:
        f.write("subjectAltName=DNS:graspd,DNS:graspd-headless,DNS:localhost,IP:127.0.0.1\n")
    ossl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj", "/CN=k8s-test-ca",
         "-keyout", "ca.key", "-out", "ca.crt")
    ossl("req", "-newkey", "rsa:2048", "-nodes", "-subj", "/CN=graspd", "-keyout", "tls.key", "-out", "tls.csr")
    ossl("x509", "-req", "-in", "tls.csr", "-CA", "ca.crt", "-CAkey", "ca.key", "-CAcreateserial", "-days", "2",
         "-out", "tls.crt", "-extfile", ext)
    with open(os.path.join(directory, "tokens"), "w") as f:
        f.write("# throwaway token of k8s_test.py\n\n" + base64.b16encode(os.urandom(16)).decode() + "\n")


def main():
    argv = sys.argv[1:]
    k8s = os.path.join(ROOT, "deploy", "k8s")
    if "--k8s-dir" in argv:
        i = argv.index("--k8s-dir")
        k8s = argv[i + 1]
        del argv[i:i + 2]
    if len(argv) != 2:
        print(__doc__)
        return 2
    graspd, graspctl = (os.path.abspath(a) for a in argv)
    if shutil.which("kubectl") is None:
        print("SKIP: kubectl not found (needed for `kubectl kustomize`)")
        return SKIP
    if shutil.which("openssl") is None:
        die("openssl not found (the TLS overlay's throwaway certificates)")

    with tempfile.TemporaryDirectory(prefix="k8s_test.") as tmp:
        # The base, as `kubectl apply -k deploy/k8s` would send it.
        base_tmp = os.path.join(tmp, "base")
        os.makedirs(base_tmp)
        serve_check(render(k8s), graspd, graspctl, False, base_tmp, k8s)

        # The TLS overlay, in a copy with throwaway inputs (the repository holds no secrets).
        copy = os.path.join(tmp, "k8s")
        # (Real inputs a deployer keeps beside the overlay, git-ignored, are not copied.)
        secret_inputs = ("tls.crt", "tls.key", "ca.crt", "ca.key", "ca.srl", "tls.csr", "tokens")
        shutil.copytree(k8s, copy, symlinks=True, ignore=shutil.ignore_patterns(*secret_inputs))
        overlay = os.path.join(copy, "overlays", "tls")
        make_tls_inputs(overlay)
        objs = render(overlay)
        tls_s = one(objs, "Secret", prefix="graspd-tls")
        auth_s = one(objs, "Secret", prefix="graspd-auth")
        if tls_s:
            check({"tls.crt", "tls.key", "ca.crt"} <= set(tls_s.get("data", {})), "[tls] Secret graspd-tls keys")
        if auth_s:
            check("tokens" in auth_s.get("data", {}), "[tls] Secret graspd-auth key tokens")
        dep = one(objs, "Deployment", "graspd")
        if dep:
            pod = dep["spec"]["template"]["spec"]
            c = [c for c in pod["containers"] if c["name"] == "graspd"][0]
            args = parse_args(c["args"])
            mounts = {m["mountPath"]: m for m in c.get("volumeMounts", [])}
            volumes = {v["name"]: v for v in pod.get("volumes", [])}
            for f, secret in (("--tls-cert", tls_s), ("--tls-key", tls_s), ("--auth-tokens", auth_s)):
                path = flag(args, f)
                m = mounts.get(os.path.dirname(path or ""))
                check(m is not None and m.get("readOnly") is True and secret is not None and
                      volumes[m["name"]].get("secret", {}).get("secretName") == secret["metadata"]["name"],
                      "[tls] %s %s is in a read-only mount of its Secret" % (f, path))
            check(flag(args, "--tls-client-ca") is None, "[tls] plain TLS (no client CA: the probes have no client certificate)")
        tls_tmp = os.path.join(tmp, "tls")
        os.makedirs(tls_tmp)
        serve_check(objs, graspd, graspctl, True, tls_tmp, k8s)

        # The registry overlay: the base with the image from a registry (what a cluster can pull).
        base_image = one(render(k8s), "Deployment", "graspd")["spec"]["template"]["spec"]["containers"][0]["image"]
        check(base_image == "localhost/graspplan/graspd:latest", "base image %s" % base_image)
        reg = render(os.path.join(copy, "overlays", "registry"))
        reg_dep = one(reg, "Deployment", "graspd")
        if check(reg_dep is not None, "[registry] Deployment graspd"):
            image = reg_dep["spec"]["template"]["spec"]["containers"][0]["image"]
            check(image == "registry.example.com/graspplan/graspd:0.1.0", "[registry] image from the registry: %s" % image)
        check_manifests(reg, False)

        # The Prometheus Operator component on the base: a ServiceMonitor for graspd-metrics alone.
        prom = os.path.join(copy, "overlays", "prometheus-operator-test")
        os.makedirs(prom)
        with open(os.path.join(prom, "kustomization.yaml"), "w") as f:
            f.write("apiVersion: kustomize.config.k8s.io/v1beta1\nkind: Kustomization\nresources:\n  - ../../base\n"
                    "components:\n  - ../../components/prometheus-operator\n")
        pobjs = render(prom)
        monitor = one(pobjs, "ServiceMonitor", "graspd")
        if check(monitor is not None, "[prometheus-operator] ServiceMonitor graspd"):
            check(monitor["apiVersion"] == "monitoring.coreos.com/v1", "[prometheus-operator] monitoring.coreos.com/v1")
            wanted = monitor["spec"]["selector"].get("matchLabels", {})
            selected = [o["metadata"]["name"] for o in by_kind(pobjs, "Service")
                        if wanted and matches(wanted, o["metadata"].get("labels", {}))]
            check(selected == ["graspd-metrics"], "[prometheus-operator] selects Service graspd-metrics alone: %s" % selected)
            endpoints = monitor["spec"].get("endpoints", [])
            check(len(endpoints) == 1 and endpoints[0].get("port") == "metrics" and
                  endpoints[0].get("path", "/metrics") == "/metrics",
                  "[prometheus-operator] scrapes port metrics at /metrics: %s" % endpoints)

    if failures:
        print("%d check(s) failed" % len(failures))
        return 1
    print("deploy/k8s: all checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
