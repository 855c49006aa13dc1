"""The Flamenco job type compiles into a pack task and render tasks of frame
chunks that depend on it, all running ecoat's batch script.

Flamenco's job compiler API (author, path, frameChunker) is replaced by a small
stand-in so the job type can run under Node.js; what is checked is the job
type's own logic: chunks and arguments."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest

from conftest import ROOT

JOB_TYPE = ROOT / "addon" / "ecoat" / "farm" / "ecoat_batch.js"

HARNESS = """
const fs = require("fs");
const nodePath = require("path");
const tasks = [];
global.print = () => {};
global.path = { join: (...parts) => parts.join("/") };
global.frameChunker = (frames, size) => {
    const [a, b] = frames.split("-").map(Number);
    const chunks = [];
    for (let s = a; s <= b; s += size) chunks.push(`${s}-${Math.min(s + size - 1, b)}`);
    return chunks;
};
global.author = {
    Task: (name, type) => ({
        name, type, commands: [], dependencies: [],
        addCommand(c) { this.commands.push(c); },
        addDependency(t) { this.dependencies.push(t.name); },
    }),
    Command: (name, params) => ({ name, params }),
};
eval(fs.readFileSync(process.argv[2], "utf8") + "\\nglobal.compileJob = compileJob; global.JOB_TYPE = JOB_TYPE;");
const job = { settings: JSON.parse(process.argv[3]), addTask(t) { tasks.push(t); } };
compileJob(job);
console.log(JSON.stringify({ tasks, keys: JOB_TYPE.settings.map((s) => s.key) }));
"""


@pytest.mark.skipif(shutil.which("node") is None, reason="Node.js is not installed")
def test_job_type_renders_chunks_through_the_batch_script(tmp_path):
    harness = tmp_path / "harness.js"
    harness.write_text(HARNESS)
    settings = {
        "frames": "1-10",
        "chunk_size": 4,
        "render_output_root": "/renders",
        "blendfile": "/shots/car.blend",
        "coating": "/coatings/utp.exr",
        "objects": "Body,Door",
    }
    r = subprocess.run(
        ["node", str(harness), str(JOB_TYPE), json.dumps(settings)],
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert {"frames", "chunk_size", "render_output_root", "coating", "objects", "blendfile"} <= set(out["keys"])
    tasks = out["tasks"]
    assert [t["name"] for t in tasks] == ["ecoat-pack", "ecoat-render-1-4", "ecoat-render-5-8", "ecoat-render-9-10"]
    # The pack task packs the coating once into the job's cache; every render
    # task depends on it and never packs.
    pack = tasks[0]["commands"][0]["params"]["args"]
    assert pack[:3] == ["--python", "{ecoat}/ecoat/batch.py", "--"]
    assert "--pack-only" in pack and pack[pack.index("--coating") + 1] == "/coatings/utp.exr"
    assert pack[pack.index("--pack-cache") + 1] == "/renders/ecoat-packs"
    assert tasks[0]["dependencies"] == []
    assert all(t["dependencies"] == ["ecoat-pack"] for t in tasks[1:])
    command = tasks[2]["commands"][0]
    assert command["name"] == "blender-render"
    assert command["params"]["blendfile"] == "/shots/car.blend"
    args = command["params"]["args"]
    assert args[:3] == ["--python", "{ecoat}/ecoat/batch.py", "--"]
    assert args[args.index("--frames") + 1] == "5-8"
    assert args[args.index("--coating") + 1] == "/coatings/utp.exr"
    assert args[args.index("--objects") + 1] == "Body,Door"
    assert "--require-packs" in args and "--pack-only" not in args
    assert args[args.index("--pack-cache") + 1] == "/renders/ecoat-packs"
