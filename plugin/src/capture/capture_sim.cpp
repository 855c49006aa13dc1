// capture_sim.cpp — the virtual gonioreflectometer (ecoat simulate-capture).
//
// For every plan sample, a pinhole camera at camera_distance_mm along
// (theta_v, phi_v) looks at the tile's centre and photographs the sample
// plane: the coated panel (the model, evaluated with each point's own light
// and camera directions), the four fiducial markers, the white patch and a
// grey board (the layout of capture.h), lit by an isotropic point light at
// light_distance_mm along (theta_i, phi_i), so that irradiance falls off
// across the sample as 1/r^2 and cos theta. A pixel records the mean radiance
// over its footprint times the exposure. The white reference is the same
// shot with the panel replaced by a white Lambertian (albedo 0.99).
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <random>
#include <thread>
#include <vector>

#include "capture/capture_io.h"
#include "core/workers.h"
#include "ecoat/angles.h"
#include "ecoat/atomic_file.h"
#include "ecoat/capture.h"
#include "ecoat/log.h"

namespace ecoat {

namespace fs = std::filesystem;
using capture::ColorConverter;
using capture::Photo;

namespace {

constexpr double kBoardAlbedo = 0.5;          // grey board around the sample
constexpr double kMarkerAlbedo = 0.03;        // black marker print
constexpr double kHoleAlbedo = kBoardAlbedo;  // the markers' holes show the board
constexpr double kWhiteAlbedo = 0.99;         // the white patch and the white reference

struct Camera {
    Vec3 position, forward, right, up;
    double focal_px = 1.0;
    int width = 1, height = 1;

    // Ray through image position (x, y) in pixels (y down).
    Vec3 ray(double x, double y) const
    {
        return forward + ((x - 0.5 * width) / focal_px) * right - ((y - 0.5 * height) / focal_px) * up;
    }
    // Image position (px) of a point (mm).
    std::pair<double, double> project(Vec3 p) const
    {
        Vec3 d = p - position;
        double z = dot(d, forward);
        return {0.5 * width + focal_px * dot(d, right) / z, 0.5 * height - focal_px * dot(d, up) / z};
    }
};

// The tile's corners u,v = 0,0; 1,0; 1,1; 0,1 in the photo, as the table's
// `corners` column writes them.
std::string corners_text(const Camera& c, double tile_mm)
{
    const double k[4][2] = {{-0.5, -0.5}, {0.5, -0.5}, {0.5, 0.5}, {-0.5, 0.5}};
    std::string out;
    char buf[64];
    for (auto& p : k) {
        auto [x, y] = c.project(Vec3{p[0] * tile_mm, p[1] * tile_mm, 0.0});
        std::snprintf(buf, sizeof buf, "%s%.4f %.4f", out.empty() ? "" : " ", x, y);
        out += buf;
    }
    return out;
}

Camera make_camera(double theta_v, double phi_v, double distance_mm, double tile_mm, int width, int height)
{
    Camera c;
    c.width = width;
    c.height = height;
    c.position = distance_mm * direction_deg(theta_v, phi_v);
    c.forward = normalize(-1.0 * c.position);
    // Image "up" points to the far side of the plane, defined even straight above.
    Vec3 far_side{-std::cos(phi_v * kDegToRad), -std::sin(phi_v * kDegToRad), 0.0};
    c.right = normalize(cross(c.forward, far_side));
    c.up = cross(c.right, c.forward);
    // Fit the layout (markers' outer corners and the white patch) with a 10% margin.
    const double m = kMarkerCentre + 0.5 * kMarkerEdge;
    const double pts[][2] = {
        {-m, -m}, {m, -m}, {m, m}, {-m, m}, {kPatchX1, -kPatchHalfHeight}, {kPatchX1, kPatchHalfHeight}};
    double tx = 1e-9, ty = 1e-9;
    for (auto& p : pts) {
        Vec3 d = Vec3{p[0] * tile_mm, p[1] * tile_mm, 0.0} - c.position;
        double z = dot(d, c.forward);
        tx = std::max(tx, std::fabs(dot(d, c.right) / z));
        ty = std::max(ty, std::fabs(dot(d, c.up) / z));
    }
    c.focal_px = std::min(0.5 * width / (1.1 * tx), 0.5 * height / (1.1 * ty));
    return c;
}

// What lies at a point of the plane (tile units, tile centred on the origin).
enum class Region { panel, marker, hole, patch, board };

Region region_at(double x, double y)
{
    if (std::fabs(x) <= kPanelHalf && std::fabs(y) <= kPanelHalf) return Region::panel;
    for (int sx : {-1, 1})
        for (int sy : {-1, 1}) {
            double dx = std::fabs(x - sx * kMarkerCentre), dy = std::fabs(y - sy * kMarkerCentre);
            if (dx <= 0.5 * kMarkerEdge && dy <= 0.5 * kMarkerEdge) {
                bool solid = sx < 0 && sy < 0;
                if (!solid && dx <= 0.5 * kMarkerHole && dy <= 0.5 * kMarkerHole) return Region::hole;
                return Region::marker;
            }
        }
    if (x >= kPatchX0 && x <= kPatchX1 && std::fabs(y) <= kPatchHalfHeight) return Region::patch;
    return Region::board;
}

double albedo_of(Region r)
{
    switch (r) {
        case Region::marker:
            return kMarkerAlbedo;
        case Region::hole:
            return kHoleAlbedo;
        case Region::patch:
            return kWhiteAlbedo;
        default:
            return kBoardAlbedo;
    }
}

struct Shot {
    const CoatingModel* model = nullptr;  // nullptr: the white reference
    double tile_mm = 5.0;
    Vec3 light;        // position, mm
    double intensity;  // W/sr, so that irradiance is cos(theta) at the tile centre
    Camera camera;
    int supersampling = 3;
};

// Radiance of one photo pixel: the mean over its footprint.
Rgb pixel_radiance(const Shot& s, int px, int py)
{
    const Camera& c = s.camera;
    auto hit = [&](double x, double y, Vec3& p) {
        Vec3 d = c.ray(x, y);
        if (d.z >= 0.0) return false;
        p = c.position + (-c.position.z / d.z) * d;
        return true;
    };
    auto irradiance = [&](Vec3 p, Vec3& wi) {
        Vec3 l = s.light - p;
        double r2 = dot(l, l);
        wi = (1.0 / std::sqrt(r2)) * l;
        return s.intensity * std::max(0.0, wi.z) / r2;
    };
    const int n = s.supersampling;
    int panel = 0;
    double acc[3] = {0, 0, 0};
    Vec3 p;
    for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i) {
            if (!hit(px + (i + 0.5) / n, py + (j + 0.5) / n, p)) continue;
            Region r = region_at(p.x / s.tile_mm, p.y / s.tile_mm);
            if (r == Region::panel) {
                ++panel;
                continue;
            }
            Vec3 wi;
            double e = irradiance(p, wi) * albedo_of(r) / kPi;
            acc[0] += e, acc[1] += e, acc[2] += e;
        }
    if (panel > 0) {
        Vec3 centre, dx, dy, wi;
        if (panel == n * n && hit(px + 0.5, py + 0.5, centre) && hit(px + 1.5, py + 0.5, dx) &&
            hit(px + 0.5, py + 1.5, dy)) {
            // The whole pixel on the panel: over each of its n x n sub-pixels,
            // the model's own mean over a square of the sub-pixel's area.
            double side = std::sqrt(length(cross(dx - centre, dy - centre))) / s.tile_mm / n;
            for (int j = 0; j < n; ++j)
                for (int i = 0; i < n; ++i) {
                    Vec3 q;
                    if (!hit(px + (i + 0.5) / n, py + (j + 0.5) / n, q)) continue;
                    double e = irradiance(q, wi);
                    Vec3 wv = normalize(c.position - q);
                    Rgb f = s.model ? s.model->brdf_pixel(q.x / s.tile_mm + 0.5, q.y / s.tile_mm + 0.5, side,
                                                          wi, wv)
                                    : Rgb{float(kWhiteAlbedo / kPi), float(kWhiteAlbedo / kPi),
                                          float(kWhiteAlbedo / kPi)};
                    acc[0] += f.r * e, acc[1] += f.g * e, acc[2] += f.b * e;
                }
            const double k = 1.0 / (n * n);
            return {float(acc[0] * k), float(acc[1] * k), float(acc[2] * k)};
        }
        // The panel's edge: its sub-pixels point by point.
        for (int j = 0; j < n; ++j)
            for (int i = 0; i < n; ++i) {
                if (!hit(px + (i + 0.5) / n, py + (j + 0.5) / n, p)) continue;
                if (region_at(p.x / s.tile_mm, p.y / s.tile_mm) != Region::panel) continue;
                double e = irradiance(p, wi);
                Vec3 wv = normalize(c.position - p);
                Rgb f = s.model ? s.model->brdf(p.x / s.tile_mm + 0.5, p.y / s.tile_mm + 0.5, wi, wv)
                                : Rgb{float(kWhiteAlbedo / kPi), float(kWhiteAlbedo / kPi),
                                      float(kWhiteAlbedo / kPi)};
                acc[0] += f.r * e, acc[1] += f.g * e, acc[2] += f.b * e;
            }
    }
    const double k = 1.0 / (n * n);
    return {float(acc[0] * k), float(acc[1] * k), float(acc[2] * k)};
}

// Also returns the brightest pixel on the tile, which 8-bit shots meter on.
Photo render(const Shot& s, float& tile_max)
{
    tile_max = 0.f;
    Photo p;
    p.width = s.camera.width;
    p.height = s.camera.height;
    p.rgb.resize(size_t(p.width) * p.height * 3);
    for (int y = 0; y < p.height; ++y)
        for (int x = 0; x < p.width; ++x) {
            Rgb c = pixel_radiance(s, x, y);
            float* o = p.at(x, y);
            o[0] = c.r, o[1] = c.g, o[2] = c.b;
            Vec3 d = s.camera.ray(x + 0.5, y + 0.5), q = s.camera.position + (-s.camera.position.z / d.z) * d;
            if (std::fabs(q.x) <= 0.5 * s.tile_mm && std::fabs(q.y) <= 0.5 * s.tile_mm)
                tile_max = std::max({tile_max, c.r, c.g, c.b});
        }
    return p;
}

const char* extension(SimulateCaptureOptions::Format f)
{
    switch (f) {
        case SimulateCaptureOptions::Format::png:
            return ".png";
        case SimulateCaptureOptions::Format::jpg:
            return ".jpg";
        default:
            return ".exr";
    }
}

// Exposes, adds noise and writes one shot; returns its exposure.
Result<double> expose_and_write(Photo photo, float tile_max, const SimulateCaptureOptions& o,
                                std::uint64_t stream, const std::string& path, const ColorConverter& color)
{
    const bool eight_bit = o.format != SimulateCaptureOptions::Format::exr;
    std::mt19937_64 rng(o.seed * 0x9E3779B97F4A7C15ull + stream);
    std::uniform_real_distribution<double> uniform(0.0, 1.0);
    double exposure = 1.0;
    if (eight_bit) {
        // Auto-exposure metered on the tile: its brightest pixel at 90% of
        // full scale. What lies around it (board, markers) may clip or sink
        // into the noise where the coating is far brighter or darker.
        exposure = tile_max > 0.f ? 0.9 / tile_max : 1.0;
    }
    exposure *= std::exp2(-o.exposure_jitter * uniform(rng));
    const double noise = o.noise >= 0.0 ? o.noise : (eight_bit ? 0.002 : 0.0);
    std::normal_distribution<double> gauss(0.0, 1.0);
    for (float& v : photo.rgb) {
        double x = v * exposure;
        if (noise > 0.0) x += noise * gauss(rng);
        v = float(eight_bit ? std::clamp(x, 0.0, 1.0) : std::max(x, 0.0));
    }
    if (Status st = capture::write_photo(path, photo, o.format, color); !st)
        return Result<double>::failure(st.error());
    return exposure;
}

Status write_table(const std::string& path, const std::vector<std::string>& files,
                   const std::vector<Sample>& samples, const std::vector<double>& exposures,
                   const std::vector<std::string>& corners)
{
    std::string text = "file,theta_i,phi_i,theta_v,phi_v,exposure,corners\n";
    char buf[512];
    for (size_t k = 0; k < files.size(); ++k) {
        const Sample& s = samples[k];
        std::snprintf(buf, sizeof buf, "%s,%.6f,%.6f,%.6f,%.6f,%.9g,%s\n", files[k].c_str(), s.theta_i,
                      s.phi_i, s.theta_v, s.phi_v, exposures[k], corners[k].c_str());
        text += buf;
    }
    return write_file_atomically(path, text);
}

// Removes an earlier capture (now at `old`): the names simulate_capture
// writes, regular files only; anything else stays, and so does the folder.
void remove_capture(const fs::path& old)
{
    std::error_code ec;
    if (!fs::is_regular_file(fs::symlink_status(old / kCaptureMarker, ec))) {
        fs::remove_all(old, ec);  // a stranger's folder, replaced as told (--overwrite)
        return;
    }
    auto ours = [](const std::string& name) {
        const size_t dot = name.find('.');
        return dot == 4 && name.find_first_not_of("0123456789") == 4 &&
               (name.substr(dot) == ".png" || name.substr(dot) == ".jpg" || name.substr(dot) == ".exr");
    };
    for (const char* sub : {"photos", "white"}) {
        std::vector<fs::path> files;
        for (fs::directory_iterator it(old / sub, ec), end; !ec && it != end; it.increment(ec))
            if (ours(it->path().filename().string()) && fs::is_regular_file(it->symlink_status(ec)))
                files.push_back(it->path());
        for (const auto& f : files) fs::remove(f, ec);
        fs::remove(old / sub, ec);  // only if now empty
    }
    for (const char* name : {"captures.csv", "white.csv", kCaptureMarker})
        if (fs::is_regular_file(fs::symlink_status(old / name, ec))) fs::remove(old / name, ec);
    fs::remove(old, ec);  // only if now empty
}

// `target` may be absent, an empty folder, or an earlier capture; anything
// else only with `overwrite`. Never the folder one works in.
Status capture_target(const fs::path& target, const std::string& dir, bool overwrite)
{
    std::error_code ec;
    const std::string refused = "cannot write the capture into '" + dir + "': ";
    const fs::path cwd = fs::current_path(ec).lexically_normal();
    if (!ec) {
        auto [t, c] = std::mismatch(target.begin(), target.end(), cwd.begin(), cwd.end());
        if (t == target.end()) return Status::failure(refused + "it is the current folder or holds it");
    }
    const fs::file_status st = fs::symlink_status(target, ec);
    if (!fs::exists(st)) return {};
    if (!fs::is_directory(st)) return Status::failure(refused + "it exists and is not a folder");
    if (fs::is_empty(target, ec) || overwrite) return {};
    if (!fs::is_regular_file(fs::symlink_status(target / kCaptureMarker, ec)))
        return Status::failure(refused + "the folder exists and is not a simulated capture (no " +
                               kCaptureMarker + "); name a new or empty folder, or give --overwrite");
    return {};
}

}  // namespace

Status simulate_capture(const SimulateCaptureOptions& o, const std::string& dir)
{
    // Wrong options (exit 2), each bounded so that the photos' numbers stay
    // finite: a light 1e300 mm away has an intensity of 1e600.
    if (o.camera_width < 8 || o.camera_height < 8 || o.camera_width > 8192 || o.camera_height > 8192)
        return Status::invalid("camera size " + std::to_string(o.camera_width) + "x" +
                               std::to_string(o.camera_height) + " must lie in 8..8192 px");
    constexpr double kFarthest = 1e7;  // mm: 10 km
    if (!(o.camera_distance_mm > 0.0) || !(o.light_distance_mm > 0.0) ||
        !(o.camera_distance_mm <= kFarthest) || !(o.light_distance_mm <= kFarthest))
        return Status::invalid("camera and light distances must be positive and at most 1e7 mm");
    if (o.supersampling < 1 || o.supersampling > 16)
        return Status::invalid("supersampling must lie in 1..16");
    if (!(o.exposure_jitter >= 0.0) || !(o.exposure_jitter <= 10.0))
        return Status::invalid("exposure jitter must lie in 0..10 stops");
    auto model = make_coating_model(o.preset, o.seed, o.parameters);
    if (!model) return Status::failure(model.error());
    auto plan = make_sampling_plan(o.plan);
    if (!plan) return Status::failure(plan.error());
    auto color = ColorConverter::open(o.color);
    if (!color) return Status::failure(color.error());
    const double tile_mm = (*model)->tile_size_mm();
    if (o.camera_distance_mm < 10.0 * tile_mm || o.light_distance_mm < 3.0 * tile_mm)
        return Status::failure(
            "the camera must be at least 10 tiles and the light 3 tiles away from the sample");

    std::error_code ec;
    fs::path target = fs::absolute(dir, ec).lexically_normal();
    if (target.filename().empty()) target = target.parent_path();
    if (Status st = capture_target(target, dir, o.overwrite); !st) return st;
    fs::create_directories(target.parent_path(), ec);           // as a new capture folder's parents are made
    auto made = make_temporary_folder(target, kCaptureMarker);  // registered; killed runs' stale ones removed
    if (!made) return Status::failure(made.error());
    const fs::path build = *made;
    struct Cleanup {
        fs::path path;
        bool keep = false;
        ~Cleanup()
        {
            std::error_code rm;
            if (!keep && !stop_requested()) fs::remove_all(path, rm);  // else the signal thread does
            unregister_temporary(path);
        }
    } cleanup{build};
    fs::create_directories(build / "photos", ec);
    if (!ec && o.white_reference) fs::create_directories(build / "white", ec);
    if (ec) return Status::failure("cannot create '" + dir + "': " + ec.message());
    // Messages name the folder given, not the temporary one.
    auto named = [&](std::string message) {
        for (size_t at; (at = message.find(build.string())) != std::string::npos;)
            message.replace(at, build.string().size(), target.string());
        return Status::failure(message);
    };

    // One photo per distinct light/camera pair: a plan can list one pair more
    // than once (bivariate anisotropic lists the pair at the normal once per
    // phi_h), and the importer fills a sample from a photo of the same pair.
    std::vector<Sample> shots;
    auto same = [](const Sample& a, const Sample& b) {
        return dot(direction_deg(a.theta_i, a.phi_i), direction_deg(b.theta_i, b.phi_i)) > 1.0 - 1e-12 &&
               dot(direction_deg(a.theta_v, a.phi_v), direction_deg(b.theta_v, b.phi_v)) > 1.0 - 1e-12;
    };
    for (const Sample& s : plan->samples)
        if (std::none_of(shots.begin(), shots.end(), [&](const Sample& t) { return same(s, t); }))
            shots.push_back(s);
    const int n = int(shots.size());
    std::vector<std::string> files(n), white_files(n);
    std::vector<double> exposures(n), white_exposures(n);
    std::vector<std::string> corners(n);
    std::atomic<int> next{0}, done{0};
    std::mutex mutex;
    std::string error;
    Progress progress("photographing " + std::to_string(n) + " samples", n);
    auto worker = [&] {
        for (int k; (k = next.fetch_add(1)) < n;) {
            const Sample& smp = shots[k];
            Shot shot;
            shot.model = model->get();
            shot.tile_mm = tile_mm;
            shot.light = o.light_distance_mm * direction_deg(smp.theta_i, smp.phi_i);
            shot.intensity = o.light_distance_mm * o.light_distance_mm;
            shot.camera = make_camera(smp.theta_v, smp.phi_v, o.camera_distance_mm, tile_mm, o.camera_width,
                                      o.camera_height);
            shot.supersampling = o.supersampling;
            corners[k] = corners_text(shot.camera, tile_mm);
            char name[32];
            std::snprintf(name, sizeof name, "%04d%s", k, extension(o.format));
            files[k] = std::string("photos/") + name;
            float tile_max = 0.f;
            Photo photo = render(shot, tile_max);
            auto e = expose_and_write(std::move(photo), tile_max, o, 2 * std::uint64_t(k),
                                      (build / files[k]).string(), *color);
            Result<double> we = 1.0;
            if (e && o.white_reference) {
                shot.model = nullptr;
                white_files[k] = std::string("white/") + name;
                Photo white = render(shot, tile_max);
                we = expose_and_write(std::move(white), tile_max, o, 2 * std::uint64_t(k) + 1,
                                      (build / white_files[k]).string(), *color);
            }
            std::lock_guard<std::mutex> lock(mutex);
            if (!e || !we) {
                if (error.empty()) error = !e ? e.error() : we.error();
                next = n;
            } else {
                exposures[k] = *e;
                white_exposures[k] = *we;
            }
            progress.step(++done);
        }
    };
    int threads = o.threads > 0 ? o.threads : int(std::max(1u, std::thread::hardware_concurrency()));
    if (std::string failed = run_workers(threads, worker); !failed.empty() && error.empty())
        error = "cannot write the capture into '" + dir + "': " + failed;
    if (!error.empty()) return named(error);
    if (o.white_reference)
        if (Status st =
                write_table((build / "white.csv").string(), white_files, shots, white_exposures, corners);
            !st)
            return named(st.error());
    if (Status st = write_table((build / "captures.csv").string(), files, shots, exposures, corners); !st)
        return named(st.error());
    if (Status st = write_file_atomically((build / kCaptureMarker).string(), "ecoat simulate-capture\n"); !st)
        return named(st.error());
    if (Status st = capture_target(target, dir, o.overwrite); !st) return st;  // again: time has passed
    if (Status st = place_folder(build, target, "captures.csv", remove_capture, kCaptureMarker); !st)
        return st;
    cleanup.keep = true;
    return {};
}

}  // namespace ecoat
