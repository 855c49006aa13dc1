// SPDX-License-Identifier: GPL-3.0-or-later
//
// Flamenco job type "ecoat Batch Render": renders a .blend with a measured
// coating through ecoat's batch script (addon/ecoat/batch.py) in two steps, as
// the OpenJD job bundles do (docs/farm.md): one "pack" task packs the coating
// (and the .blend's own) into the job's pack cache; the render tasks, each a
// chunk of frames sharing one Cycles session, depend on it and never pack
// (they fail, saying so, when a pack is missing). The batch writes EXR and PNG
// per frame and skips frames already written, so a re-queued task resumes.
//
// Install: copy this file into the Flamenco Manager's `scripts/` folder and
// restart the Manager; set the two-way variable `ecoat` to the folder that
// holds ecoat's add-on (the folder containing `ecoat/batch.py`) on every
// Worker platform. Workers need the ecoat build (build/bin/ecoat) next to it,
// or ECOAT_BIN in their environment.

const JOB_TYPE = {
    label: "ecoat Batch Render",
    settings: [
        { key: "frames", type: "string", required: true,
          eval: "f'{C.scene.frame_start}-{C.scene.frame_end}'",
          description: "Frames to render: '47', '1-30', '3, 5-10'" },
        { key: "chunk_size", type: "int32", default: 4, visible: "submission",
          description: "Frames per Blender task" },
        { key: "render_output_root", type: "string", subtype: "dir_path", required: true, visible: "submission",
          description: "Folder for the EXR and PNG frames" },
        { key: "coating", type: "string", subtype: "file_path", required: false, visible: "submission",
          description: "Optional: an ecoat dataset (.exr) to assign before rendering" },
        { key: "objects", type: "string", required: false, visible: "submission",
          description: "Optional: comma-separated objects the coating goes on (default: those already coated)" },
        { key: "pack_cache", type: "string", subtype: "dir_path", required: false, visible: "submission",
          description: "Optional: the job's pack cache (default: ecoat-packs beside the frames)" },
        { key: "blendfile", type: "string", required: true, visible: "web",
          description: "The .blend file to render" },
    ],
};

function compileJob(job) {
    const settings = job.settings;
    const packTask = author.Task("ecoat-pack", "blender");
    packTask.addCommand(author.Command("blender-render", {
        exe: "{blender}",
        exeArgs: "{blenderArgs}",
        argsBefore: [],
        blendfile: settings.blendfile,
        args: ecoatPackArgs(settings),
    }));
    job.addTask(packTask);
    for (const chunk of frameChunker(settings.frames, settings.chunk_size)) {
        const task = author.Task(`ecoat-render-${chunk}`, "blender");
        task.addCommand(author.Command("blender-render", {
            exe: "{blender}",
            exeArgs: "{blenderArgs}",
            argsBefore: [],
            blendfile: settings.blendfile,
            args: ecoatBatchArgs(settings, chunk),
        }));
        task.addDependency(packTask);
        job.addTask(task);
    }
}

function packCache(settings) {
    return settings.pack_cache || path.join(settings.render_output_root, "ecoat-packs");
}

// Arguments after the .blend: pack the coating and the .blend's own, once.
function ecoatPackArgs(settings) {
    const args = [
        "--python", path.join("{ecoat}", "ecoat", "batch.py"), "--",
        "--pack-only", "--pack-cache", packCache(settings),
    ];
    if (settings.coating) {
        args.push("--coating", settings.coating);
    }
    return args;
}

// Arguments after the .blend: run ecoat's batch script on one chunk, never packing.
function ecoatBatchArgs(settings, chunk) {
    const args = [
        "--python", path.join("{ecoat}", "ecoat", "batch.py"), "--",
        "--out", settings.render_output_root,
        "--frames", chunk,
        "--pack-cache", packCache(settings),
        "--require-packs",
    ];
    if (settings.coating) {
        args.push("--coating", settings.coating);
        if (settings.objects) {
            args.push("--objects", settings.objects);
        }
    }
    return args;
}
