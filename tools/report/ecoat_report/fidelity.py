"""ecoat's fidelity report: how well each representation reproduces a coating.

    ecoat-report --out DIR [--quick] [--ecoat build/bin/ecoat]
    python -m ecoat_report --out DIR [--quick]        (the same)

Every number compares a representation, sampled by `ecoat synth` from the
physical model, against that model itself (`synth:NAME`, the ground truth),
through `ecoat lookup`. The scene: a cylinder (a curved panel) seen from above
by an orthographic camera, under a point light, with the coating's tangent
along the curve. Written: DIR/index.html (tables, plots, image grids),
DIR/report.json (every number), DIR/*.png.

Sections (issue 4): 1. static fidelity (PSNR, PU21-PSNR) per preset and
representation; 2. dynamics: per-pixel variance over frames of a light turning
about the vertical axis, against the ground truth's; 3. the cost of fixing
phi_d; 4. sampling steps; 5. clear-coat refraction (the grid inside the coat,
the lookup refracting the directions); 6. images captured against error;
7. the pixel lifetime (docs/cli.md, the paper's Fig. 4): a high-contrast pixel's
response as the light sweeps the plane, its width and how smooth it is.
"""

from __future__ import annotations

import argparse
import html
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .metrics import LUMA, psnr, pu21_psnr  # noqa: E402

REPRESENTATIONS = [  # label, representation, synth options, lookup options
    ("BTF raw", "btf", [], ["--specular-fix", "off"]),
    ("BTF + Fresnel fix", "btf", [], []),
    ("isotropic", "isotropic", [], []),
    ("bivariate isotropic 2°/2°", "bivariate-isotropic", ["--step-theta-h", "2", "--step-theta-d", "2"], []),
    ("bivariate isotropic 5°/15°", "bivariate-isotropic", [], []),
    ("anisotropic", "anisotropic", [], []),
    ("bivariate anisotropic", "bivariate-anisotropic", [], []),
]
PRESETS = ("vmp", "silverdollar", "utp", "polychromatic")


class Ecoat:
    def __init__(self, binary: Path, work: Path, tile: int):
        self.binary, self.work, self.tile = binary, work, tile

    def run(self, *args: str, stdin: str | bytes | None = None) -> str | bytes:
        r = subprocess.run(
            [str(self.binary), "--log-level", "warning", *args],
            input=stdin,
            capture_output=True,
            text=not isinstance(stdin, bytes),
            check=False,
        )
        if r.returncode != 0:
            err = r.stderr if isinstance(r.stderr, str) else r.stderr.decode(errors="replace")
            raise RuntimeError(f"ecoat {' '.join(args[:3])}: {err.strip()}")
        return r.stdout

    def synth(self, preset: str, rep: str, options: list[str], tile: int) -> Path:
        name = "-".join([preset, rep, *[o.strip("-") for o in options], str(tile)])
        out = self.work / f"{name}.exr"
        if not out.is_file():
            self.run(
                "synth",
                "--preset",
                preset,
                "--representation",
                rep,
                "--tile-size",
                str(tile),
                *options,
                "--out",
                str(out),
            )
        return out

    def lookup(self, dataset: str, queries: np.ndarray, options: list[str] = ()) -> np.ndarray:
        """queries: (N, 6) theta_i phi_i theta_v phi_v u v -> (N, 3) BRDF. The
        ground truth averages over the pixels of the datasets' tiles, as a
        dataset's texels do."""
        if dataset.startswith("synth:"):
            options = [*options, "--synth-pixels", str(self.tile)]
        out = self.run(
            *"lookup --binary --dataset".split(),
            dataset,
            *options,
            stdin=np.ascontiguousarray(queries, dtype="<f8").tobytes(),
        )
        return np.frombuffer(out, dtype="<f4").astype(np.float64).reshape(-1, 3)


class Cylinder:
    """A cylinder of radius R (mm) along y, seen from +z; tiles of tile_mm."""

    def __init__(self, width: int, height: int, radius_mm: float = 10.0, tile_mm: float = 5.0):
        x = ((np.arange(width) + 0.5) / width * 1.6 - 0.8) * radius_mm
        y = ((np.arange(height) + 0.5) / height * 0.8 - 0.4) * radius_mm
        self.x, self.y = np.meshgrid(x, y)
        self.z = np.sqrt(radius_mm**2 - self.x**2)
        self.n = np.stack([self.x / radius_mm, np.zeros_like(self.x), self.z / radius_mm], -1)
        self.t = np.stack([self.z / radius_mm, np.zeros_like(self.x), -self.x / radius_mm], -1)
        self.b = np.cross(self.n, self.t)
        self.u = radius_mm * np.arcsin(self.x / radius_mm) / tile_mm
        self.v = self.y / tile_mm
        self.shape = self.x.shape
        self.radius = radius_mm

    def queries(self, light: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lookup queries for a point light at `light` (mm), and each pixel's
        irradiance factor cos(theta_i) / d^2 (0 where unlit)."""
        p = np.stack([self.x, self.y, self.z], -1)
        to_light = light - p
        d2 = np.sum(to_light**2, -1)
        wi = to_light / np.sqrt(d2)[..., None]
        wv = np.broadcast_to(np.array([0.0, 0.0, 1.0]), wi.shape)

        def local(w):
            return np.stack([np.sum(w * self.t, -1), np.sum(w * self.b, -1), np.sum(w * self.n, -1)], -1)

        li, lv = local(wi), local(wv)

        def angles(w):
            return np.degrees(np.arccos(np.clip(w[..., 2], -1, 1))), np.degrees(np.arctan2(w[..., 1], w[..., 0]))

        ti, pi = angles(li)
        tv, pv = angles(lv)
        q = np.stack([ti, pi, tv, pv, self.u, self.v], -1).reshape(-1, 6)
        irradiance = np.where(li[..., 2] > 0, li[..., 2] / d2, 0.0).reshape(-1) * self.radius**2
        return q, irradiance


def render(ecoat: Ecoat, dataset: str, scene: Cylinder, lights: list[np.ndarray], options=()) -> np.ndarray:
    """(frames, H, W, 3) images for the lights, in one lookup call."""
    qs, irr = zip(*(scene.queries(light) for light in lights), strict=True)
    brdf = ecoat.lookup(dataset, np.concatenate(qs), list(options))
    return (brdf * np.concatenate(irr)[:, None]).reshape(len(lights), *scene.shape, 3)


def _rotate(v: np.ndarray, axis: str, angle: np.ndarray) -> np.ndarray:
    """Rotates the rows of v (N, 3) by angle (N,) about the z or y axis."""
    c, s = np.cos(angle), np.sin(angle)
    x, y, z = v.T
    if axis == "z":
        return np.stack([c * x - s * y, s * x + c * y, z], axis=1)
    return np.stack([c * x + s * z, y, -s * x + c * z], axis=1)


def _direction(theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=1)


def with_phi_d(theta_i, phi_i, theta_v, phi_v, phi_d_deg: float):
    """The pairs (degrees) with the same theta_h, phi_h and theta_d but phi_d
    set to phi_d_deg (Rusinkiewicz's half-difference angles): what a grid that
    fixes phi_d stores for them. Returns theta_i, phi_i, theta_v, phi_v."""
    wi, wv = _direction(*np.radians([theta_i, phi_i])), _direction(*np.radians([theta_v, phi_v]))
    h = wi + wv
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    theta_h, phi_h = np.arccos(np.clip(h[:, 2], -1, 1)), np.arctan2(h[:, 1], h[:, 0])
    d = _rotate(_rotate(wi, "z", -phi_h), "y", -theta_h)
    theta_d = np.arccos(np.clip(d[:, 2], -1, 1))
    wi2 = _rotate(
        _rotate(_direction(theta_d, np.full_like(theta_d, math.radians(phi_d_deg))), "y", theta_h), "z", phi_h
    )
    wv2 = 2 * np.sum(wi2 * h, axis=1, keepdims=True) * h - wi2
    angles = [np.degrees(np.arccos(np.clip(w[:, 2], -1, 1))) for w in (wi2, wv2)]
    azimuths = [np.degrees(np.arctan2(w[:, 1], w[:, 0])) % 360 for w in (wi2, wv2)]
    return angles[0], azimuths[0], angles[1], azimuths[1]


def to_display(image: np.ndarray, white: float) -> np.ndarray:
    return np.clip(image / white, 0, 1) ** (1 / 2.2)


def ecoat_binary() -> Path | None:
    """$ECOAT_BIN, else the build of the repository this package lives in,
    else `ecoat` on the PATH."""
    if os.environ.get("ECOAT_BIN"):
        return Path(os.environ["ECOAT_BIN"])
    built = Path(__file__).resolve().parents[3] / "build" / "bin" / "ecoat"
    if built.is_file():
        return built
    found = shutil.which("ecoat")
    return Path(found) if found else None


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True)
    parser.add_argument("--quick", action="store_true", help="small images, few frames and presets (tests)")
    parser.add_argument("--ecoat", type=Path, default=None, help="the ecoat command line (default: see ecoat_binary)")
    args = parser.parse_args(argv)
    binary = args.ecoat or ecoat_binary()
    if binary is None or not binary.is_file():
        print(
            f"ecoat-report: the ecoat command line was not found at '{binary}': build it (./run build), "
            "pass --ecoat or set ECOAT_BIN",
            file=sys.stderr,
        )
        return 1
    out = Path(args.out)
    (out / "data").mkdir(parents=True, exist_ok=True)
    quick = args.quick
    presets = ("silverdollar", "polychromatic") if quick else PRESETS
    tile = 8 if quick else 16
    ecoat = Ecoat(binary, out / "data", tile)
    scene = Cylinder(*((40, 20) if quick else (80, 40)))
    light = np.array([3.0, 2.0, 25.0])
    frames = 24 if quick else 720
    start = time.perf_counter()
    report: dict = {"quick": quick, "presets": list(presets), "tile_px": tile, "image_px": list(scene.shape[::-1])}

    def log(msg):
        print(f"report: {msg} ({time.perf_counter() - start:.0f} s)", flush=True)

    # 1, 6: static fidelity and images captured.
    static, grids = {}, {}
    for preset in presets:
        truth = render(ecoat, f"synth:{preset}", scene, [light])[0]
        row, images = {}, [("ground truth", truth)]
        for label, rep, synth_opts, lookup_opts in REPRESENTATIONS:
            dataset = ecoat.synth(preset, rep, synth_opts, tile)
            image = render(ecoat, str(dataset), scene, [light], lookup_opts)[0]
            count = json.loads(ecoat.run("plan", "--representation", rep, *synth_opts))["count"]
            row[label] = {"psnr": psnr(image, truth), "pu21_psnr": pu21_psnr(image, truth), "images": count}
            images.append((label, image))
        static[preset], grids[preset] = row, images
        log(f"static fidelity of {preset}")
    report["static"] = static

    # 2: dynamics, the light turning about the vertical axis at 60 degrees' elevation.
    dynamics = {}
    turn = [
        np.array([25 * math.cos(a) * 0.5, 25 * math.sin(a) * 0.5, 25 * math.sqrt(0.75)])
        for a in np.linspace(0, 2 * math.pi, frames, endpoint=False)
    ]
    for preset in presets:
        truth_var = (render(ecoat, f"synth:{preset}", scene, turn) @ LUMA).var(axis=0)
        row = {"ground truth": 1.0}
        maps = {"ground truth": truth_var}
        for label, rep, synth_opts, lookup_opts in REPRESENTATIONS:
            dataset = ecoat.synth(preset, rep, synth_opts, tile)
            var = (render(ecoat, str(dataset), scene, turn, lookup_opts) @ LUMA).var(axis=0)
            row[label] = float(var.mean() / max(truth_var.mean(), 1e-30))
            maps[label] = var
        dynamics[preset] = row
        fig, axes = plt.subplots(1, len(maps), figsize=(2.2 * len(maps), 1.6))
        top = np.percentile(maps["ground truth"], 99) or 1.0
        for ax, (label, var) in zip(axes, maps.items(), strict=True):
            ax.imshow(np.clip(var / top, 0, 1), cmap="magma")
            ax.set_title(label, fontsize=6)
            ax.axis("off")
        fig.savefig(out / f"variance-{preset}.png", dpi=120, bbox_inches="tight")
        plt.close(fig)
        log(f"dynamics of {preset} over {frames} frames")
    report["dynamics"] = {"frames": frames, "step_deg": 360 / frames, "variance_ratio": dynamics}

    # 3: the cost of fixing phi_d, on BRDF data (tile means) at random pairs.
    rng = np.random.default_rng(1)
    pairs = 200 if quick else 600
    cos_max = math.cos(math.radians(75))
    dirs = [(np.degrees(np.arccos(rng.uniform(cos_max, 1, pairs))), rng.uniform(0, 360, pairs)) for _ in range(2)]
    # Tile means over the texel centres, where a dataset holds its samples.
    uvs = [((i + 0.5) / tile, (j + 0.5) / tile) for i in range(tile) for j in range(tile)]
    q = np.array(
        [[dirs[0][0][k], dirs[0][1][k], dirs[1][0][k], dirs[1][1][k], u, v] for k in range(pairs) for u, v in uvs]
    )

    def tile_means(dataset: str, queries: np.ndarray = q, options: list[str] = ()) -> np.ndarray:
        return ecoat.lookup(dataset, queries, options).reshape(-1, len(uvs), 3).mean(axis=1)

    phi_values = [0, 45, 90] if quick else [0, 15, 30, 45, 60, 75, 90]
    # Besides the cost through the grid, the cost without it: the model itself
    # at each pair with its phi_d replaced, against the model at the pair, over
    # the same points of the tile, for the first 200 pairs; pairs whose
    # replacement leaves the device's 75 degrees are left out.
    few = min(pairs, 200)
    moved = {}  # phi_d -> (pairs kept, their queries)
    for phi in phi_values:
        ti, pi, tv, pv = with_phi_d(dirs[0][0][:few], dirs[0][1][:few], dirs[1][0][:few], dirs[1][1][:few], phi)
        keep = (ti <= 75) & (tv <= 75)
        moved[phi] = keep, np.array([[ti[k], pi[k], tv[k], pv[k], u, v] for k in range(few) if keep[k] for u, v in uvs])

    def model_cost(preset: str, phi: int, truth: np.ndarray, options: list[str] = ()) -> float:
        keep, queries = moved[phi]
        return pu21_psnr(tile_means(f"synth:{preset}", queries, options), truth[:few][keep])

    # Why it costs: the same at phi_d = 90 without refraction into the coat.
    flat = ["--param", "coat_ior=1.0"]
    phi_cost, phi_model_cost, no_refraction = {}, {}, {}
    for preset in presets:
        truth = tile_means(f"synth:{preset}")
        phi_cost[preset] = {
            str(phi): pu21_psnr(
                tile_means(str(ecoat.synth(preset, "bivariate-isotropic", ["--phi-d", str(phi)], tile))), truth
            )
            for phi in phi_values
        }
        phi_model_cost[preset] = {str(phi): model_cost(preset, phi, truth) for phi in phi_values}
        flat_truth = tile_means(f"synth:{preset}", q[: few * len(uvs)], flat)
        no_refraction[preset] = model_cost(preset, 90, flat_truth, flat)
        log(f"phi_d cost of {preset}")
    report["phi_d_cost_model_pu21_psnr"] = phi_model_cost
    report["phi_d_cost_model_without_refraction_pu21_psnr"] = no_refraction
    report["phi_d_cost_pu21_psnr"] = phi_cost

    # 4: sampling steps of the bivariate isotropic representation.
    steps_h = [2, 6, 10] if quick else [2, 4, 6, 8, 10]
    steps_d = [2, 14] if quick else [2, 8, 14]
    sampling = {}
    for preset in presets:
        truth = render(ecoat, f"synth:{preset}", scene, [light])[0]
        table = {}
        for h in steps_h:
            for d in steps_d:
                opts = ["--step-theta-h", str(h), "--step-theta-d", str(d)]
                image = render(ecoat, str(ecoat.synth(preset, "bivariate-isotropic", opts, tile)), scene, [light])[0]
                table[f"{h}/{d}"] = pu21_psnr(image, truth)
        sampling[preset] = table
        log(f"sampling steps of {preset}")
    report["sampling_steps_pu21_psnr"] = sampling

    # 5: refraction through the clear coat before indexing. The same budget of
    # 83 images, as the paper's 5/15 degree grid outside the coat and as a
    # 3/10 degree grid inside it (--refraction-ior 1.5), against the truth.
    refraction = {}
    for preset in presets:
        truth_image = render(ecoat, f"synth:{preset}", scene, [light])[0]
        truth_brdf = tile_means(f"synth:{preset}")
        row = {}
        for label, opts in (
            ("outside the coat (5°/15°)", []),
            (
                "inside the coat (3°/10°, n = 1.5)",
                ["--refraction-ior", "1.5", "--step-theta-h", "3", "--step-theta-d", "10"],
            ),
        ):
            dataset = str(ecoat.synth(preset, "bivariate-isotropic", opts, tile))
            image = render(ecoat, dataset, scene, [light])[0]
            count = json.loads(ecoat.run("plan", "--representation", "bivariate-isotropic", *opts))["count"]
            row[label] = {
                "static_pu21_psnr": pu21_psnr(image, truth_image),
                "brdf_pu21_psnr": pu21_psnr(tile_means(dataset), truth_brdf),
                "images": count,
            }
        refraction[preset] = row
        log(f"refraction of {preset}")
    report["refraction"] = refraction

    # 7: pixel lifetime, camera at 45 degrees, the light sweeping the plane in 1 degree steps.
    lifetime = {}
    for preset in ("silverdollar", "utp", "polychromatic") if quick else PRESETS:
        lifetime[preset] = json.loads(ecoat.run("lifetime", "--dataset", f"synth:{preset}"))
    # Where the paper's 5 degree theta_h grid samples that sweep: light at 45 + 2 theta_h.
    plan = json.loads(ecoat.run("plan", "--representation", "bivariate-isotropic", "--step-theta-d", "15"))
    theta_h = sorted({round(x["theta_h"], 3) for x in plan["samples"]})
    lifetime_grid = sorted({45 + sign * 2 * t for t in theta_h for sign in (-1, 1) if -80 <= 45 + sign * 2 * t <= 80})
    report["lifetime"] = {"presets": lifetime, "theta_h_grid_light_deg": [round(g, 3) for g in lifetime_grid]}
    log("pixel lifetime")

    findings = compare_with_paper(report)
    report["findings"] = findings
    write_outputs(out, report, grids, steps_h, steps_d)
    log(f"written to {out}")
    return 0


def compare_with_paper(report: dict) -> list[str]:
    """Plain statements of where the numbers agree with the paper and where not."""
    f = []
    costs = [row["90"] for row in report["phi_d_cost_pu21_psnr"].values()]
    model = {preset: row["90"] for preset, row in report["phi_d_cost_model_pu21_psnr"].items()}
    within = [p for p, v in model.items() if v >= 45]
    flat = report["phi_d_cost_model_without_refraction_pu21_psnr"]
    verdict = (
        "agrees"
        if len(within) == len(model)
        else (f"agrees for {', '.join(within)}, lower for the others" if within else "lower than the paper")
    )
    f.append(
        "Fixing phi_d = 90: "
        + ", ".join(f"{p} {v:.1f}" for p, v in model.items())
        + f" dB PU21-PSNR on BRDF data for the phi_d replacement alone; {min(costs):.1f} to {max(costs):.1f} dB "
        "through the 5°/15° grid"
        + (", whose theta steps cost most of it" if np.mean(list(model.values())) > np.mean(costs) else "")
        + f" (paper: 45 to 58 dB) — {verdict}. Without refraction into the coat (coat_ior = 1): "
        + ", ".join(f"{p} {v:.1f}" for p, v in flat.items())
        + " dB; mirror flakes glint by the half vector, which refraction moves as phi_d turns, while a "
        "grating's orders follow the light's direction itself."
    )
    dyn = report["dynamics"]["variance_ratio"]
    iso = np.mean(
        [row["isotropic"] for row in dyn.values()] + [row["bivariate isotropic 5°/15°"] for row in dyn.values()]
    )
    aniso = np.mean(
        [row["anisotropic"] for row in dyn.values()] + [row["bivariate anisotropic"] for row in dyn.values()]
    )
    btf = np.mean([row["BTF + Fresnel fix"] for row in dyn.values()])
    f.append(
        f"Dynamics (variance against the ground truth's): isotropic kinds {iso:.2f}, anisotropic kinds "
        f"{aniso:.2f}, BTF + fix {btf:.2f} (paper: isotropic lose most dynamics, anisotropic keep it, slightly "
        f"better than BTF + fix) — {'agrees' if iso < aniso else 'does not agree'} on isotropic against "
        f"anisotropic; {'agrees' if aniso >= btf else 'does not agree'} on anisotropic against "
        "BTF + fix."
    )
    static = report["static"]
    bi = np.mean([row["bivariate isotropic 5°/15°"]["pu21_psnr"] for row in static.values()])
    iso_s = np.mean([row["isotropic"]["pu21_psnr"] for row in static.values()])
    btf_s = np.mean([row["BTF + Fresnel fix"]["pu21_psnr"] for row in static.values()])
    f.append(
        f"Static: bivariate isotropic 5°/15° {bi:.1f} dB, isotropic {iso_s:.1f} dB, BTF + fix {btf_s:.1f} dB "
        f"(paper: bivariate close to isotropic, both better than BTF + fix near the highlight) — "
        f"{'agrees' if abs(bi - iso_s) < 3 and min(bi, iso_s) > btf_s else 'does not fully agree'}."
    )
    steps = report["sampling_steps_pu21_psnr"]
    fine_h = np.mean([v for row in steps.values() for k, v in row.items() if k.startswith("2/")])
    coarse_h = np.mean([v for row in steps.values() for k, v in row.items() if k.startswith("10/")])
    d_spread = np.mean(
        [abs(row[f"{h}/2"] - row[f"{h}/14"]) for row in steps.values() for h in {int(k.split("/")[0]) for k in row}]
    )
    f.append(
        f"Sampling: theta_h 2° to 10° costs {fine_h - coarse_h:.1f} dB; theta_d 2° to 14° changes {d_spread:.1f} "
        f"dB (paper: sensitive to the theta_h step, hardly to theta_d) — "
        f"{'agrees' if fine_h - coarse_h > d_spread else 'does not agree'}."
    )
    rows = report["refraction"].values()
    gain = np.mean(
        [
            r["inside the coat (3°/10°, n = 1.5)"]["brdf_pu21_psnr"] - r["outside the coat (5°/15°)"]["brdf_pu21_psnr"]
            for r in rows
        ]
    )
    f.append(
        f"Clear-coat refraction (the paper's future work): a grid inside the coat changes the BRDF error by "
        f"{gain:+.1f} dB PU21-PSNR for the same 83 images — it {'lowers' if gain > 0 else 'does not lower'} the "
        "error against the ground truth."
    )
    life = report["lifetime"]["presets"]
    widths = [row["median_lifetime_deg"] for row in life.values()]
    fine = [name for name in ("silverdollar", "utp") if name in life]
    poly = life["polychromatic"]
    wider = all(poly["median_lifetime_deg"] > life[n]["median_lifetime_deg"] for n in fine)
    smoother = all(poly["median_irregularity"] < life[n]["median_irregularity"] for n in fine)
    in_range = 5 <= min(widths) and max(widths) <= 10
    f.append(
        f"Pixel lifetime (median of the 16 highest-contrast pixels, 350 DPI): {min(widths):.1f}° to "
        f"{max(widths):.1f}° (paper: 5° to 10°) — {'agrees' if in_range else 'does not agree'}; "
        f"polychromatic {poly['median_lifetime_deg']:.1f}° against "
        + ", ".join(f"{n} {life[n]['median_lifetime_deg']:.1f}°" for n in fine)
        + f", irregularity {poly['median_irregularity']:.3f} against "
        + ", ".join(f"{life[n]['median_irregularity']:.3f}" for n in fine)
        + " (paper: wider and smoother for polychromatic) — "
        + ("agrees" if wider and smoother else "does not agree")
        + " (the fine flakes' peaks carry the shoulders of several flakes in one pixel)."
    )
    return f


def write_outputs(out: Path, report: dict, grids: dict, steps_h, steps_d) -> None:
    (out / "report.json").write_text(json.dumps(report, indent=2, default=float))
    for preset, images in grids.items():
        white = np.percentile(images[0][1] @ LUMA, 99) or 1.0
        fig, axes = plt.subplots(1, len(images), figsize=(2.2 * len(images), 1.6))
        for ax, (label, image) in zip(axes, images, strict=True):
            ax.imshow(to_display(image, white))
            ax.set_title(label, fontsize=6)
            ax.axis("off")
        fig.savefig(out / f"static-{preset}.png", dpi=120, bbox_inches="tight")
        plt.close(fig)
    # 6: images captured against error.
    fig, ax = plt.subplots(figsize=(5, 3.2))
    for preset, row in report["static"].items():
        ax.scatter([r["images"] for r in row.values()], [r["pu21_psnr"] for r in row.values()], label=preset)
    ax.set_xscale("log")
    ax.set_xlabel("images captured")
    ax.set_ylabel("PU21-PSNR (dB)")
    ax.legend(fontsize=7)
    fig.savefig(out / "images-vs-error.png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 3.2))
    for n, (preset, row) in enumerate(report["phi_d_cost_pu21_psnr"].items()):
        ax.plot([int(k) for k in row], list(row.values()), marker="o", color=f"C{n}", label=f"{preset}, 5°/15° grid")
        model = report["phi_d_cost_model_pu21_psnr"][preset]
        ax.plot(
            [int(k) for k in model],
            list(model.values()),
            marker="s",
            ls="--",
            color=f"C{n}",
            label=f"{preset}, model only",
        )
    ax.set_xlabel("fixed phi_d (degrees)")
    ax.set_ylabel("PU21-PSNR on BRDF data (dB)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1))
    fig.savefig(out / "phi-d-cost.png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    fig, axes = plt.subplots(
        1, len(report["sampling_steps_pu21_psnr"]), figsize=(3.2 * len(report["sampling_steps_pu21_psnr"]), 2.6)
    )
    for ax, (preset, row) in zip(np.atleast_1d(axes), report["sampling_steps_pu21_psnr"].items(), strict=True):
        grid = np.array([[row[f"{h}/{d}"] for d in steps_d] for h in steps_h])
        im = ax.imshow(grid, cmap="viridis")
        ax.set_xticks(range(len(steps_d)), [f"{d}°" for d in steps_d])
        ax.set_yticks(range(len(steps_h)), [f"{h}°" for h in steps_h])
        ax.set_xlabel("theta_d step")
        ax.set_ylabel("theta_h step")
        ax.set_title(preset, fontsize=8)
        fig.colorbar(im, ax=ax, label="dB")
    fig.savefig(out / "sampling-steps.png", dpi=120, bbox_inches="tight")
    plt.close(fig)

    # 7: the paper's Fig. 4, each preset's highest-contrast pixel over the sweep.
    life = report["lifetime"]
    fig, axes = plt.subplots(1, len(life["presets"]), figsize=(2.6 * len(life["presets"]), 2.2), sharey=True)
    for ax, (preset, row) in zip(np.atleast_1d(axes), life["presets"].items(), strict=True):
        curve = np.array(row["curve"]) / max(max(row["curve"]), 1e-30)
        ax.plot(row["light_deg"], curve, lw=1)
        grid = [g for g in life["theta_h_grid_light_deg"] if 0 <= g <= 80]
        ax.plot(grid, np.interp(grid, row["light_deg"], curve), "o", mfc="none", mec="red", ms=4)
        ax.set_xlim(0, 80)
        ax.set_title(f"{preset}: {row['peak']['width_deg']:.1f}°", fontsize=8)
        ax.set_xlabel("light elevation (degrees)")
    np.atleast_1d(axes)[0].set_ylabel("excess luminance / peak")
    fig.savefig(out / "lifetime.png", dpi=120, bbox_inches="tight")
    plt.close(fig)

    def table(rows: dict, keys: list[str], fmt) -> str:
        head = "".join(f"<th>{html.escape(k)}</th>" for k in keys)
        body = "".join(
            f"<tr><th>{html.escape(name)}</th>" + "".join(f"<td>{fmt(row, k)}</td>" for k in keys) + "</tr>"
            for name, row in rows.items()
        )
        return f"<table><tr><th></th>{head}</tr>{body}</table>"

    def number_table(key: str) -> str:
        """A preset x setting table of report[key], one decimal."""
        return table(report[key], list(next(iter(report[key].values()))), lambda row, k: f"{row[k]:.1f}")

    labels = [r[0] for r in REPRESENTATIONS]
    parts = [
        "<!doctype html><meta charset='utf-8'><title>ecoat fidelity report</title>",
        "<style>body{font-family:sans-serif;max-width:1100px}td,th{padding:2px 6px;font-size:12px}"
        "table{border-collapse:collapse}tr:nth-child(even){background:#f4f4f4}</style>",
        "<h1>ecoat fidelity report</h1>",
        f"<p>{'Quick variant: ' if report['quick'] else ''}presets {', '.join(report['presets'])}; tiles of "
        f"{report['tile_px']} px; images {report['image_px'][0]}×{report['image_px'][1]} px of a cylinder under a "
        "point light; ground truth: the physical model itself.</p>",
        "<h2>Findings</h2><ul>" + "".join(f"<li>{html.escape(x)}</li>" for x in report["findings"]) + "</ul>",
        "<h2>1. Static fidelity (PSNR / PU21-PSNR, dB)</h2>",
        table(report["static"], labels, lambda row, k: f"{row[k]['psnr']:.1f} / {row[k]['pu21_psnr']:.1f}"),
        *(f"<p><img src='static-{p}.png' alt='{p}'></p>" for p in report["static"]),
        f"<h2>2. Dynamics ({report['dynamics']['frames']} frames, {report['dynamics']['step_deg']:g}° steps): "
        "mean per-pixel variance over the ground truth's</h2>",
        table(report["dynamics"]["variance_ratio"], ["ground truth", *labels], lambda row, k: f"{row[k]:.3f}"),
        *(f"<p><img src='variance-{p}.png' alt='{p}'></p>" for p in report["dynamics"]["variance_ratio"]),
        "<h2>3. The cost of fixing phi_d (PU21-PSNR on BRDF data, dB)</h2>",
        number_table("phi_d_cost_pu21_psnr"),
        "<p>Without the grid: the model at each pair with its phi_d replaced, against the model at the pair "
        "(only what fixing phi_d loses):</p>",
        number_table("phi_d_cost_model_pu21_psnr"),
        "<p>The same at phi_d = 90° without refraction into the coat (coat_ior = 1): "
        + ", ".join(f"{p} {v:.1f} dB" for p, v in report["phi_d_cost_model_without_refraction_pu21_psnr"].items())
        + ".</p>",
        "<p><img src='phi-d-cost.png' alt='phi_d cost'></p>",
        "<h2>4. Sampling steps (bivariate isotropic, PU21-PSNR, dB)</h2>",
        number_table("sampling_steps_pu21_psnr"),
        "<p><img src='sampling-steps.png' alt='sampling steps'></p>",
        "<h2>5. Clear-coat refraction: the grid inside the coat (PU21-PSNR, dB: static / BRDF)</h2>",
        table(
            report["refraction"],
            list(next(iter(report["refraction"].values()))),
            lambda row, k: (
                f"{row[k]['static_pu21_psnr']:.1f} / {row[k]['brdf_pu21_psnr']:.1f} ({row[k]['images']} images)"
            ),
        ),
        "<h2>6. Images captured against error</h2><p><img src='images-vs-error.png' alt='images vs error'></p>",
        "<h2>7. Pixel lifetime (camera at 45°, the light sweeping the plane in 1° steps, 350 DPI)</h2>",
        "<p>Medians over the 16 pixels of highest contrast. Irregularity: the RMS departure of a pixel's peak "
        "from a clean bell of the same height and width, over the height. Red circles: where the 5° theta_h grid "
        "samples the sweep.</p>",
        table(
            report["lifetime"]["presets"],
            ["median_lifetime_deg", "median_irregularity"],
            lambda row, k: f"{row[k]:.3f}",
        ),
        "<p><img src='lifetime.png' alt='pixel lifetime'></p>",
    ]
    (out / "index.html").write_text("\n".join(parts))


def cli() -> int:
    return main(sys.argv[1:])
