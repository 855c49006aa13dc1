// import_images.cpp — captured photographs to a dataset (ecoat import images).
//
// Steps: read the table (CSV or JSON) and check every row; infer or build the
// plan and match each plan sample to a photograph within a tolerance; for each
// matched photograph read it (OIIO), convert its colour to linear Rec.709
// (OCIO), find the tile (crop, corners or the fiducial markers), rectify it
// (homography, OIIO's warp) to the tile size and divide by the exposure; then
// divide by the white reference at the same geometry and multiply by
// albedo / pi (or multiply by a calibration factor) to get the BRDF in 1/sr.
#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "capture_io.h"
#include "ecoat/angles.h"
#include "ecoat/atomic_file.h"
#include "ecoat/capture.h"
#include "ecoat/log.h"
#include "ecoat/lookup.h"

namespace ecoat {

namespace fs = std::filesystem;
using capture::ColorConverter;
using capture::Photo;
using capture::Point2;

namespace {

// One photograph of the table.
struct Row {
    int number = 0;  // 1-based data row (the CSV header and the JSON wrapper not counted)
    std::string file;
    double theta_i = 0, phi_i = 0, theta_v = 0, phi_v = 0;
    double exposure = 1.0;
    bool has_corners = false;
    std::array<Point2, 4> corners{};
    std::string color_space;  // empty: the option's (UTIA names one per file type)
};

struct Table {
    std::string path;
    std::vector<Row> rows;
    std::string where(const Row& r) const { return "table '" + path + "' row " + std::to_string(r.number); }
};

std::string trim(std::string s)
{
    auto not_space = [](unsigned char c) { return !std::isspace(c); };
    s.erase(s.begin(), std::find_if(s.begin(), s.end(), not_space));
    s.erase(std::find_if(s.rbegin(), s.rend(), not_space).base(), s.end());
    return s;
}

std::string lower(std::string s)
{
    for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

// Splits one CSV line; double quotes protect commas ("" is a quote).
std::vector<std::string> split_csv(const std::string& line)
{
    std::vector<std::string> out;
    std::string cur;
    bool quoted = false;
    for (size_t k = 0; k < line.size(); ++k) {
        char c = line[k];
        if (quoted) {
            if (c == '"' && k + 1 < line.size() && line[k + 1] == '"')
                cur += '"', ++k;
            else if (c == '"')
                quoted = false;
            else
                cur += c;
        } else if (c == '"') {
            quoted = true;
        } else if (c == ',') {
            out.push_back(trim(cur));
            cur.clear();
        } else {
            cur += c;
        }
    }
    out.push_back(trim(cur));
    return out;
}

bool parse_number(const std::string& text, double& out)
{
    std::string t = trim(text);
    if (t.empty()) return false;
    const char* b = t.data();
    auto [p, ec] = std::from_chars(b, b + t.size(), out);
    return ec == std::errc() && p == b + t.size() && std::isfinite(out);
}

// Fields of one row by column name, then checked into a Row.
using Fields = std::map<std::string, std::string>;

Status make_row(const Table& table, const Fields& f, Row& row)
{
    const std::string at = table.where(row);
    auto get = [&](const char* name) -> const std::string* {
        auto it = f.find(name);
        return it == f.end() ? nullptr : &it->second;
    };
    const std::string* file = get("file");
    if (!file || trim(*file).empty()) return Status::failure(at + ": no file");
    fs::path p(trim(*file));
    if (p.is_relative()) p = fs::path(table.path).parent_path() / p;
    row.file = p.lexically_normal().string();
    struct Angle {
        const char* name;
        double* value;
        bool elevation;
    } angles[] = {{"theta_i", &row.theta_i, true},
                  {"phi_i", &row.phi_i, false},
                  {"theta_v", &row.theta_v, true},
                  {"phi_v", &row.phi_v, false}};
    for (auto& a : angles) {
        const std::string* text = get(a.name);
        if (!text) return Status::failure(at + ": no " + a.name);
        if (!parse_number(*text, *a.value))
            return Status::failure(at + " (photo '" + row.file + "'): " + a.name + " '" + *text +
                                   "' is not a number");
        bool ok =
            a.elevation ? (*a.value >= 0.0 && *a.value <= 90.0) : (*a.value >= -360.0 && *a.value <= 360.0);
        if (!ok)
            return Status::failure(at + " (photo '" + row.file + "'): " + a.name + " = " + trim(*text) +
                                   " degrees is out of range " + (a.elevation ? "[0, 90]" : "[-360, 360]"));
    }
    row.phi_i = wrap_degrees(row.phi_i);
    row.phi_v = wrap_degrees(row.phi_v);
    if (const std::string* e = get("exposure"); e && !trim(*e).empty()) {
        if (!parse_number(*e, row.exposure) || !(row.exposure > 0.0))
            return Status::failure(at + " (photo '" + row.file + "'): exposure '" + *e +
                                   "' is not a positive number");
    }
    if (const std::string* c = get("corners"); c && !trim(*c).empty()) {
        std::string text = *c;
        std::replace(text.begin(), text.end(), ';', ' ');
        std::istringstream in(text);
        std::vector<double> v;
        std::string token;
        while (in >> token) {
            double x;
            if (!parse_number(token, x))
                return Status::failure(at + " (photo '" + row.file + "'): corners: '" + token +
                                       "' is not a number");
            v.push_back(x);
        }
        if (v.size() != 8)
            return Status::failure(at + " (photo '" + row.file +
                                   "'): corners: expected 8 numbers (x0 y0 .. x3 y3), got " +
                                   std::to_string(v.size()));
        for (int k = 0; k < 4; ++k) row.corners[k] = {v[2 * k], v[2 * k + 1]};
        row.has_corners = true;
    }
    return {};
}

std::string json_text(const nlohmann::json& v)
{
    if (v.is_string()) return v.get<std::string>();
    if (v.is_array()) {
        std::string s;
        for (const auto& x : v) s += json_text(x) + " ";
        return s;
    }
    return v.dump();
}

Result<Table> read_table(const std::string& path)
{
    using R = Result<Table>;
    // Only a regular file: a FIFO would block the read for ever.
    if (std::string why = input_file_problem(path); !why.empty())
        return R::failure("cannot read table '" + path + "': " + why);
    errno = 0;
    std::ifstream in(path, std::ios::binary);
    if (!in)
        return R::failure("cannot read table '" + path +
                          "': " + (errno ? std::strerror(errno) : "it cannot be opened"));
    std::stringstream ss;
    ss << in.rdbuf();
    const std::string text = ss.str();
    Table t;
    t.path = path;
    const size_t first = text.find_first_not_of(" \t\r\n");
    if (first != std::string::npos && (text[first] == '[' || text[first] == '{')) {
        nlohmann::json j;
        try {
            j = nlohmann::json::parse(text);
        } catch (const std::exception& e) {
            return R::failure("table '" + path + "': not valid JSON: " + e.what());
        }
        const nlohmann::json* rows = &j;
        if (j.is_object()) {
            if (!j.contains("samples") || !j["samples"].is_array())
                return R::failure("table '" + path + "': a JSON object needs a 'samples' array");
            rows = &j["samples"];
        }
        if (!rows->is_array()) return R::failure("table '" + path + "': expected an array of rows");
        int number = 0;
        for (const auto& r : *rows) {
            Row row;
            row.number = ++number;
            if (!r.is_object()) return R::failure(t.where(row) + ": not an object");
            Fields f;
            for (auto it = r.begin(); it != r.end(); ++it) f[lower(it.key())] = json_text(it.value());
            if (Status st = make_row(t, f, row); !st) return R::failure(st.error());
            t.rows.push_back(row);
        }
    } else {
        std::istringstream lines(text);
        std::string line;
        std::vector<std::string> header;
        int number = 0;
        while (std::getline(lines, line)) {
            if (!line.empty() && line.back() == '\r') line.pop_back();
            if (trim(line).empty() || trim(line)[0] == '#') continue;
            auto cells = split_csv(line);
            if (header.empty()) {
                for (auto& c : cells) header.push_back(lower(c));
                if (std::find(header.begin(), header.end(), "file") == header.end())
                    return R::failure("table '" + path + "': the header row has no 'file' column (got '" +
                                      line + "')");
                continue;
            }
            Row row;
            row.number = ++number;
            if (cells.size() != header.size())
                return R::failure(t.where(row) + ": " + std::to_string(cells.size()) +
                                  " fields, the header has " + std::to_string(header.size()));
            Fields f;
            for (size_t k = 0; k < header.size(); ++k) f[header[k]] = cells[k];
            if (Status st = make_row(t, f, row); !st) return R::failure(st.error());
            t.rows.push_back(row);
        }
    }
    if (t.rows.empty()) return R::failure("table '" + path + "': no rows");
    // The same light/camera pair twice with different files.
    std::map<std::array<long, 4>, const Row*> seen;
    for (const Row& r : t.rows) {
        // Keyed to 0.001 degrees; azimuths of a pole direction do not count.
        std::array<long, 4> key = {
            std::lround(r.theta_i * 1000), r.theta_i < 1e-3 ? 0 : std::lround(r.phi_i * 1000),
            std::lround(r.theta_v * 1000), r.theta_v < 1e-3 ? 0 : std::lround(r.phi_v * 1000)};
        auto [it, inserted] = seen.emplace(key, &r);
        if (!inserted && it->second->file != r.file)
            return R::failure(t.where(r) + " (photo '" + r.file + "'): the same light/camera pair as row " +
                              std::to_string(it->second->number) + " (photo '" + it->second->file +
                              "') with a different file");
    }
    return t;
}

// ---- Matching rows to plan samples -------------------------------------------

// A light/camera pair as the representation sees it: isotropic ones only
// through theta_i, theta_v and the azimuth between them (put the camera at
// azimuth 0), the others as they are.
struct PairKey {
    Vec3 wi, wv;
};

bool rotation_invariant(Representation r)
{
    return r == Representation::isotropic || r == Representation::bivariate_isotropic;
}

PairKey key_of(double ti, double pi, double tv, double pv, Representation rep)
{
    if (rep == Representation::bivariate_anisotropic) {
        // Light and camera together: only the half vector counts, so a light
        // shifted beside a coaxial camera (the table's actual direction)
        // matches the sample its half vector lands on.
        Vec3 h = normalize(direction_deg(ti, pi) + direction_deg(tv, pv));
        return {h, h};
    }
    if (!rotation_invariant(rep)) return {direction_deg(ti, pi), direction_deg(tv, pv)};
    // With either direction on the pole the azimuth between them is undefined.
    double dphi = (ti < 1e-4 || tv < 1e-4) ? 0.0 : std::fabs(wrap_degrees(pi - pv + 180.0) - 180.0);
    return {direction_deg(ti, dphi), direction_deg(tv, 0.0)};
}

// cos of the larger of the two angles between the pairs (1: identical);
// reciprocity (light and camera swapped) counts as the same pair except for BTF.
double similarity(const PairKey& a, const PairKey& b, bool reciprocal)
{
    double direct = std::min(dot(a.wi, b.wi), dot(a.wv, b.wv));
    if (!reciprocal) return direct;
    return std::max(direct, std::min(dot(a.wi, b.wv), dot(a.wv, b.wi)));
}

struct Matching {
    SamplingPlan plan;
    std::vector<int> row_of_sample;  // -1: missing
    std::vector<int> sample_of_row;  // -1: extra
    std::vector<std::string> extra_reason;
    int missing = 0, extras = 0;
};

Matching match(const SamplingPlan& plan, const Table& table, double tolerance_deg)
{
    Matching m;
    m.plan = plan;
    const Representation rep = plan.options.representation;
    const bool reciprocal = rep != Representation::btf;
    const int ns = int(plan.samples.size()), nr = int(table.rows.size());
    std::vector<PairKey> sk(ns), rk(nr);
    for (int s = 0; s < ns; ++s) {
        const Sample& p = plan.samples[s];
        sk[s] = key_of(p.theta_i, p.phi_i, p.theta_v, p.phi_v, rep);
    }
    for (int r = 0; r < nr; ++r) {
        const Row& p = table.rows[r];
        rk[r] = key_of(p.theta_i, p.phi_i, p.theta_v, p.phi_v, rep);
    }
    const double cos_tol = std::cos(tolerance_deg * kDegToRad);
    std::vector<double> best_sim(ns, -2.0);
    m.row_of_sample.assign(ns, -1);
    m.sample_of_row.assign(nr, -1);
    m.extra_reason.assign(nr, "");
    std::vector<int> nearest(nr, -1);
    for (int r = 0; r < nr; ++r) {
        double best = -2.0;
        for (int s = 0; s < ns; ++s) {
            double sim = similarity(rk[r], sk[s], reciprocal);
            if (sim > best) best = sim, nearest[r] = s;
        }
        if (best < cos_tol) {
            m.extra_reason[r] = "no plan sample within " + std::to_string(tolerance_deg) + " degrees";
            continue;
        }
        int s = nearest[r];
        if (best > best_sim[s]) {
            if (m.row_of_sample[s] >= 0)
                m.extra_reason[m.row_of_sample[s]] = "sample " + std::to_string(s) + " has a closer photo";
            best_sim[s] = best;
            m.row_of_sample[s] = r;
        } else {
            m.extra_reason[r] = "sample " + std::to_string(s) + " has a closer photo";
        }
    }
    for (int s = 0; s < ns; ++s)
        if (m.row_of_sample[s] >= 0) m.sample_of_row[m.row_of_sample[s]] = s;
    // A plan may list one pair more than once (bivariate anisotropic: the
    // pair at the normal once per phi_h): one photo serves them all.
    for (int s = 0; s < ns; ++s) {
        if (m.row_of_sample[s] >= 0) continue;
        for (int t = 0; t < ns && m.row_of_sample[s] < 0; ++t)
            if (m.row_of_sample[t] >= 0 && t != s && similarity(sk[s], sk[t], false) > 1.0 - 1e-12)
                m.row_of_sample[s] = m.row_of_sample[t];
        if (m.row_of_sample[s] < 0) ++m.missing;
    }
    for (int r = 0; r < nr; ++r)
        if (m.sample_of_row[r] < 0) ++m.extras;
    return m;
}

// Steps the table's own angles show, for the half-difference plans.
std::vector<PlanOptions> candidate_plans(const Table& table)
{
    std::vector<double> th, td, pd, ph;
    double max_elev = 0.0;
    for (const Row& r : table.rows) {
        HalfDiffDeg a =
            half_diff_from_directions(direction_deg(r.theta_i, r.phi_i), direction_deg(r.theta_v, r.phi_v));
        th.push_back(a.theta_h);
        td.push_back(a.theta_d);
        pd.push_back(fold_phi_d_deg(a.phi_d));
        ph.push_back(a.phi_h);
        max_elev = std::max({max_elev, r.theta_i, r.theta_v});
    }
    auto min_gap = [](std::vector<double> v) {
        std::sort(v.begin(), v.end());
        double gap = 0.0;
        for (size_t k = 1; k < v.size(); ++k) {
            double d = v[k] - v[k - 1];
            if (d > 0.25 && (gap == 0.0 || d < gap)) gap = d;
        }
        return gap;
    };
    double th_min = 0.0;
    for (double t : th)
        if (t > 0.05 && (th_min == 0.0 || t < th_min)) th_min = t;
    std::vector<PlanOptions> out;
    const Representation reps[] = {Representation::bivariate_isotropic, Representation::isotropic,
                                   Representation::anisotropic, Representation::bivariate_anisotropic,
                                   Representation::btf};
    for (Representation rep : reps) {
        PlanOptions paper = PlanOptions::paper_defaults(rep);
        out.push_back(paper);
        if (rep == Representation::btf) continue;
        PlanOptions seen = paper;
        // theta_h_1 = 90 / n^2 for the square-root axis, so n = sqrt(90 / theta_h_1).
        if (th_min > 0.0 && rep != Representation::bivariate_anisotropic) {
            double n = std::round(std::sqrt(90.0 / th_min));
            if (n >= 1.0) seen.step_theta_h = 90.0 / n;
        } else if (rep == Representation::bivariate_anisotropic && min_gap(th) > 0.0) {
            seen.step_theta_h = min_gap(th);
        }
        if (min_gap(td) > 0.0) seen.step_theta_d = min_gap(td);
        if (min_gap(pd) > 0.0) seen.step_phi_d = min_gap(pd);
        if (min_gap(ph) > 0.0) seen.step_phi_h = min_gap(ph);
        // Round to 1e-3 degrees: steps come from printed angles.
        for (double* s : {&seen.step_theta_h, &seen.step_theta_d, &seen.step_phi_d, &seen.step_phi_h})
            *s = std::round(*s * 1000.0) / 1000.0;
        seen.max_elevation = std::max(paper.max_elevation, std::ceil(max_elev * 100.0 - 1e-6) / 100.0);
        out.push_back(seen);
    }
    return out;
}

std::string describe_plan(const PlanOptions& o)
{
    char buf[200];
    std::snprintf(buf, sizeof buf, "%s (steps theta_h %g, theta_d %g, phi_d %g, phi_h %g; max elevation %g)",
                  std::string(representation_name(o.representation)).c_str(), o.step_theta_h, o.step_theta_d,
                  o.step_phi_d, o.step_phi_h, o.max_elevation);
    return buf;
}

std::string describe_sample(const SamplingPlan& plan, int s)
{
    const Sample& p = plan.samples[s];
    char buf[160];
    std::snprintf(buf, sizeof buf, "sample %d (theta_i %.2f, phi_i %.2f, theta_v %.2f, phi_v %.2f)", s,
                  p.theta_i, p.phi_i, p.theta_v, p.phi_v);
    return buf;
}

Result<Matching> choose_plan(const Table& table, const ImportImagesOptions& o)
{
    using R = Result<Matching>;
    std::vector<PlanOptions> candidates;
    if (o.plan)
        candidates.push_back(*o.plan);
    else
        candidates = candidate_plans(table);
    std::optional<Matching> best;
    for (const PlanOptions& c : candidates) {
        auto plan = make_sampling_plan(c);
        if (!plan) {
            if (o.plan) return R::failure(plan.error());
            continue;  // a step the angles suggest that makes no plan
        }
        Matching m = match(*plan, table, o.tolerance_deg);
        int matched = int(plan->samples.size()) - m.missing;
        if (matched == 0) continue;
        auto rank = [](const Matching& x) { return std::make_pair(x.missing, x.extras); };
        if (!best || rank(m) < rank(*best)) best = std::move(m);
    }
    if (!best)
        return R::failure("table '" + table.path + "': its angles fit no plan (no photo lies within " +
                          std::to_string(o.tolerance_deg) + " degrees of any plan sample)");
    Matching& m = *best;
    const int matched = int(m.plan.samples.size()) - m.missing;
    std::string first_extra;
    for (size_t r = 0; r < m.sample_of_row.size() && first_extra.empty(); ++r)
        if (m.sample_of_row[r] < 0)
            first_extra = "; the first photo off it is row " + std::to_string(table.rows[r].number) + " ('" +
                          table.rows[r].file + "')";
    if (!o.plan && (m.extras > matched || (m.missing > 0 && !o.allow_missing)))
        return R::failure("table '" + table.path + "': its angles fit no plan; the closest, " +
                          describe_plan(m.plan.options) + ", misses " + std::to_string(m.missing) + " of " +
                          std::to_string(m.plan.samples.size()) + " samples and leaves " +
                          std::to_string(m.extras) + " of " + std::to_string(table.rows.size()) +
                          " photos unmatched" + first_extra +
                          " (give --representation and the steps, or --allow-missing)");
    if (m.missing > 0 && !o.allow_missing) {
        std::string list;
        int shown = 0;
        for (size_t s = 0; s < m.row_of_sample.size() && shown < 5; ++s)
            if (m.row_of_sample[s] < 0) list += (shown++ ? "; " : "") + describe_sample(m.plan, int(s));
        return R::failure(
            "table '" + table.path + "': " + std::to_string(m.missing) + " of " +
            std::to_string(m.plan.samples.size()) + " samples of " + describe_plan(m.plan.options) +
            " have no photo within " + std::to_string(o.tolerance_deg) + " degrees: " + list +
            (m.missing > shown ? "; ..." : "") + " (--allow-missing fills them from the nearest)");
    }
    return std::move(*best);
}

// ---- Fiducial markers ---------------------------------------------------------

struct Blob {
    double area = 0.0;      // dark pixels
    double darkness = 0.0;  // sum of darkness weights (pixel units)
    double cx = 0.0, cy = 0.0;
    int x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // bounding box, inclusive
};

// The four markers' centres, in the layout's order (-,-), (+,-), (+,+), (-,+).
Result<std::array<Point2, 4>> find_markers(const Photo& p)
{
    using R = Result<std::array<Point2, 4>>;
    const int w = p.width, h = p.height;
    std::vector<float> lum(size_t(w) * h);
    for (size_t k = 0; k < lum.size(); ++k)
        lum[k] = 0.2126f * p.rgb[k * 3] + 0.7152f * p.rgb[k * 3 + 1] + 0.0722f * p.rgb[k * 3 + 2];
    std::vector<float> sorted = lum;
    std::nth_element(sorted.begin(), sorted.begin() + long(sorted.size() / 2), sorted.end());
    const float bg = sorted[sorted.size() / 2];  // the board fills most of the view
    if (!(bg > 0.f)) return R::failure("the photo is black");
    // Markers are far darker (albedo 0.03) than the board (0.5): a pixel
    // counts as dark when black covers about half of it or more.
    const float threshold = 0.6f * bg;
    std::vector<int> label(lum.size(), -1);
    std::vector<Blob> blobs;
    std::vector<int> stack;
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            size_t i = size_t(y) * w + x;
            if (lum[i] >= threshold || label[i] >= 0) continue;
            Blob b{0, 0, 0, 0, x, y, x, y};
            bool border = false;
            int id = int(blobs.size());
            stack.assign(1, int(i));
            label[i] = id;
            while (!stack.empty()) {
                int j = stack.back();
                stack.pop_back();
                int jx = j % w, jy = j / w;
                b.area += 1.0;
                b.x0 = std::min(b.x0, jx), b.x1 = std::max(b.x1, jx);
                b.y0 = std::min(b.y0, jy), b.y1 = std::max(b.y1, jy);
                if (jx == 0 || jy == 0 || jx == w - 1 || jy == h - 1) border = true;
                // 8-connected, so that a thin ring seen at a grazing angle stays one blob.
                const int nb[8][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}, {1, 1}, {1, -1}, {-1, 1}, {-1, -1}};
                for (auto& d : nb) {
                    int nx = jx + d[0], ny = jy + d[1];
                    if (nx < 0 || ny < 0 || nx >= w || ny >= h) continue;
                    size_t n = size_t(ny) * w + nx;
                    if (lum[n] < threshold && label[n] < 0) label[n] = id, stack.push_back(int(n));
                }
            }
            if (border) b.area = -1.0;  // cut by the frame: not a marker
            blobs.push_back(b);
        }
    // Darkness-weighted centroids over each blob's box grown by one pixel:
    // a pixel's weight is the fraction of it the black marker covers, so the
    // centroid is sub-pixel; the hole and the board (one grey) weigh nothing.
    std::vector<Blob> cand;
    for (Blob b : blobs) {
        if (b.area < 3.0) continue;
        double sw = 0, sx = 0, sy = 0;
        for (int y = std::max(0, b.y0 - 1); y <= std::min(h - 1, b.y1 + 1); ++y)
            for (int x = std::max(0, b.x0 - 1); x <= std::min(w - 1, b.x1 + 1); ++x) {
                // 0.94 bg: the board's radiance less the black print's (albedo 0.03 of 0.5).
                double wgt = std::clamp((bg - lum[size_t(y) * w + x]) / (0.94 * bg), 0.0, 1.0);
                sw += wgt, sx += wgt * (x + 0.5), sy += wgt * (y + 0.5);
            }
        if (sw <= 0) continue;
        b.darkness = sw, b.cx = sx / sw, b.cy = sy / sw;
        cand.push_back(b);
    }
    std::sort(cand.begin(), cand.end(), [](const Blob& a, const Blob& b) { return a.darkness > b.darkness; });
    if (cand.size() > 10) cand.resize(10);
    if (cand.size() < 4)
        return R::failure("markers cannot be found: " + std::to_string(cand.size()) +
                          " dark marker-like blobs, 4 needed");
    // The four markers have about the same size (the camera is far away); the
    // solid one is the darkest by 1 / (1 - (hole / edge)^2).
    const double solid_ratio = 1.0 / (1.0 - (kMarkerHole / kMarkerEdge) * (kMarkerHole / kMarkerEdge));
    double best_score = -1.0;
    std::array<int, 4> best{};
    const int n = int(cand.size());
    for (int a = 0; a < n; ++a)
        for (int b = a + 1; b < n; ++b)
            for (int c = b + 1; c < n; ++c)
                for (int d = c + 1; d < n; ++d) {
                    std::array<int, 4> q = {a, b, c, d};  // sorted by darkness: q[0] the solid one
                    double rest = (cand[b].darkness + cand[c].darkness + cand[d].darkness) / 3.0;
                    double lo = std::min({cand[b].darkness, cand[c].darkness, cand[d].darkness});
                    if (lo < 0.75 * rest) continue;
                    double r = cand[a].darkness / rest;
                    if (r < 1.0 + 0.45 * (solid_ratio - 1.0) || r > 1.0 + 1.8 * (solid_ratio - 1.0)) continue;
                    double score = rest;  // the largest such group
                    if (score > best_score) best_score = score, best = q;
                }
    if (best_score < 0)
        return R::failure("markers cannot be found: no four blobs of one size with one solid marker among " +
                          std::to_string(n) + " dark blobs");
    // Order: from the solid marker, the layout's corners go counter-clockwise
    // seen from above, which is clockwise on screen in image coordinates
    // (y down) for a camera above the sample... so sort by angle about the
    // centre and take the direction with the layout's orientation.
    Point2 centre{0, 0};
    for (int k : best) centre.x += cand[k].cx / 4, centre.y += cand[k].cy / 4;
    std::array<int, 4> order = best;
    std::sort(order.begin(), order.end(), [&](int i, int j) {
        return std::atan2(cand[i].cy - centre.y, cand[i].cx - centre.x) <
               std::atan2(cand[j].cy - centre.y, cand[j].cx - centre.x);
    });
    // Increasing atan2 with y down turns clockwise on screen; the layout's
    // (-,-) -> (+,-) -> (+,+) seen from above (a camera looking down, image
    // y down) is counter-clockwise on screen, i.e. decreasing angle.
    std::reverse(order.begin(), order.end());
    while (order[0] != best[0]) std::rotate(order.begin(), order.begin() + 1, order.end());
    std::array<Point2, 4> out;
    for (int k = 0; k < 4; ++k) out[k] = {cand[order[k]].cx, cand[order[k]].cy};
    return out;
}

// The tile's corners from the markers' centres: the homography from the
// layout (markers at ±kMarkerCentre) to the photo, applied to ±0.5.
Result<std::array<Point2, 4>> tile_corners_from_markers(const std::array<Point2, 4>& markers)
{
    const double m = kMarkerCentre;
    std::array<Point2, 4> layout = {Point2{-m, -m}, Point2{m, -m}, Point2{m, m}, Point2{-m, m}};
    std::array<double, 9> hm{};
    if (!capture::homography(layout, markers, hm))
        return Result<std::array<Point2, 4>>::failure("markers cannot be found: the four lie in a line");
    std::array<Point2, 4> out;
    const double c[4][2] = {{-0.5, -0.5}, {0.5, -0.5}, {0.5, 0.5}, {-0.5, 0.5}};
    for (int k = 0; k < 4; ++k) {
        double x = c[k][0], y = c[k][1];
        double wz = hm[6] * x + hm[7] * y + hm[8];
        out[k] = {(hm[0] * x + hm[1] * y + hm[2]) / wz, (hm[3] * x + hm[4] * y + hm[5]) / wz};
    }
    return out;
}

// ---- One photograph to a tile -----------------------------------------------

// With `given` corners the photo's own geometry is not looked for; the
// corners used are returned in `used`.
Result<std::vector<float>> tile_of(const Table& table, const Row& row, const ImportImagesOptions& o,
                                   const ColorConverter& color, const std::array<Point2, 4>* given,
                                   std::array<Point2, 4>& used)
{
    using R = Result<std::vector<float>>;
    const std::string at = table.where(row);
    auto photo = read_photo(row.file, color, row.color_space.empty() ? o.color.color_space : row.color_space);
    if (!photo) return R::failure(at + ": " + photo.error());
    std::array<Point2, 4> corners;
    const double w = photo->width, h = photo->height;
    switch (given ? TileGeometry::Mode::corners : o.geometry.mode) {
        case TileGeometry::Mode::unset:  // import_images refuses it before any photo is read
            return R::failure(at + ": no rectification chosen");
        case TileGeometry::Mode::whole:
            corners = {Point2{0, 0}, Point2{w, 0}, Point2{w, h}, Point2{0, h}};
            break;
        case TileGeometry::Mode::crop: {
            auto [x, y, cw, ch] = o.geometry.crop;
            if (x < 0 || y < 0 || x + cw > w || y + ch > h)
                return R::failure(at + " (photo '" + row.file + "'): --crop lies outside the " +
                                  std::to_string(int(w)) + "x" + std::to_string(int(h)) + " photo");
            corners = {Point2{x, y}, Point2{x + cw, y}, Point2{x + cw, y + ch}, Point2{x, y + ch}};
            break;
        }
        case TileGeometry::Mode::corners:
            if (given) {
                corners = *given;
                break;
            }
            if (!row.has_corners)
                return R::failure(at + " (photo '" + row.file + "'): no corners in this row");
            corners = row.corners;
            break;
        case TileGeometry::Mode::markers: {
            auto m = find_markers(*photo);
            if (!m) return R::failure(at + " (photo '" + row.file + "'): " + m.error());
            auto c = tile_corners_from_markers(*m);
            if (!c) return R::failure(at + " (photo '" + row.file + "'): " + c.error());
            corners = *c;
            break;
        }
    }
    used = corners;
    auto tile = capture::rectify(*photo, corners, o.tile_size);
    if (!tile) return R::failure(at + " (photo '" + row.file + "'): " + tile.error());
    const float inv = float(1.0 / row.exposure);
    for (float& v : *tile) v *= inv;
    return tile;
}

// Tiles of the matched rows, in parallel; the first failure in row order wins.
// `given`: per row, corners to use instead of the photo's own (or empty);
// `used` receives the corners of every row.
Status tiles_of(const Table& table, const std::vector<int>& rows, const ImportImagesOptions& o,
                const ColorConverter& color, std::vector<std::vector<float>>& out, const std::string& what,
                const std::vector<std::array<Point2, 4>>& given, std::vector<std::array<Point2, 4>>& used)
{
    out.assign(rows.size(), {});
    used.assign(rows.size(), {});
    int threads = o.threads > 0 ? o.threads : int(std::max(1u, std::thread::hardware_concurrency()));
    std::atomic<size_t> next{0};
    std::atomic<long> done{0};
    std::mutex mutex;
    size_t failed_at = rows.size();
    std::string error;
    Progress progress(what, long(rows.size()));
    auto worker = [&] {
        for (size_t k; (k = next.fetch_add(1)) < rows.size();) {
            std::array<Point2, 4> corners{};
            auto t =
                tile_of(table, table.rows[rows[k]], o, color, given.empty() ? nullptr : &given[k], corners);
            std::lock_guard<std::mutex> lock(mutex);
            if (!t) {
                if (k < failed_at) failed_at = k, error = t.error();
                next = rows.size();  // stop the others
            } else {
                out[k] = t.take();
                used[k] = corners;
            }
            progress.step(++done);
        }
    };
    std::vector<std::thread> pool;
    for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
    worker();
    for (auto& t : pool) t.join();
    if (!error.empty()) return Status::failure(error);
    return {};
}

double mean_luminance(const std::vector<float>& t)
{
    double s = 0;
    for (size_t k = 0; k + 2 < t.size(); k += 3) s += 0.2126 * t[k] + 0.7152 * t[k + 1] + 0.0722 * t[k + 2];
    return s / double(std::max<size_t>(1, t.size() / 3));
}

// The plan's "diffuse part": the samples whose half vector lies at least
// this far from the normal, where a coating's specular lobes (the clear coat,
// a metal's highlight, the flakes' glints, which sit within about 25 degrees
// of the mirror direction) have faded and what remains is a diffuse base, no
// brighter than a white reference. Near the highlight any glossy coating is
// brighter than white, and says nothing about the white.
constexpr double kDiffuseHalfAngleDeg = 30.0;
// A white "far darker than the sample": the sample's BRDF over twice a
// perfect white's (2 / pi) at every diffuse sample (a wrong exposure of the
// white, the tables swapped).
constexpr double kFarDarker = 2.0;

// What a white reference can tell about itself: that it is far darker than
// the sample everywhere on the diffuse part of the plan. `where(k)` names
// the white's row of matched sample k. (A white texel at or below the
// camera's black is refused where the ratio is taken.)
template <class Where>
Status check_white_reference(const SamplingPlan& plan, const std::vector<int>& samples,
                             const std::vector<std::vector<float>>& tiles,
                             const std::vector<std::vector<float>>& white_tiles, double albedo, Where where)
{
    double lowest = 1e300;
    size_t lowest_k = 0, diffuse = 0;
    for (size_t k = 0; k < samples.size(); ++k) {
        const Sample& p = plan.samples[size_t(samples[k])];
        const Vec3 h = normalize(direction_deg(p.theta_i, p.phi_i) + direction_deg(p.theta_v, p.phi_v));
        if (std::acos(clamp_unit(h.z)) * kRadToDeg < kDiffuseHalfAngleDeg) continue;
        const double white = mean_luminance(white_tiles[k]);
        const double ratio = white > 0.0 ? mean_luminance(tiles[k]) / white : 1e300;
        ++diffuse;
        if (ratio < lowest) lowest = ratio, lowest_k = k;
    }
    if (diffuse == 0 || lowest * albedo <= kFarDarker) return {};
    char ratio_text[32];
    std::snprintf(ratio_text, sizeof ratio_text, "%.3g", lowest);
    return Status::failure(
        "white reference " + where(lowest_k) + ": far darker than the sample at every one of " +
        std::to_string(diffuse) + " diffuse geometries (half angle >= " +
        std::to_string(int(kDiffuseHalfAngleDeg)) + " deg; sample / white >= " + ratio_text +
        ", where no coating beats a white): its exposure is wrong, or the tables are swapped");
}

}  // namespace

namespace {

Result<Dataset> import_table(const Table& table_in, const ImportImagesOptions& o,
                             const ColorConverter& color_in)
{
    using R = Result<Dataset>;
    const Table* table = &table_in;
    const ColorConverter* color = &color_in;
    auto matching = choose_plan(*table, o);
    if (!matching) return R::failure(matching.error());
    Matching& m = *matching;
    log_info("table '" + table->path + "': " + describe_plan(m.plan.options) + ", " +
             std::to_string(m.plan.samples.size() - m.missing) + " of " +
             std::to_string(m.plan.samples.size()) + " samples photographed");
    for (size_t r = 0; r < table->rows.size(); ++r)
        if (m.sample_of_row[r] < 0)
            log_warning(table->where(table->rows[r]) + " (photo '" + table->rows[r].file +
                        "') is extra: " + m.extra_reason[r]);

    std::vector<int> samples, rows;
    for (size_t s = 0; s < m.row_of_sample.size(); ++s)
        if (m.row_of_sample[s] >= 0) samples.push_back(int(s)), rows.push_back(m.row_of_sample[s]);

    // The white reference, matched to the same plan.
    std::optional<Table> white;
    std::vector<int> white_rows;
    if (!o.white_reference.empty()) {
        auto wt = read_table(o.white_reference);
        if (!wt) return R::failure("--white-reference: " + wt.error());
        white = wt.take();
        Matching wm = match(m.plan, *white, o.tolerance_deg);
        for (size_t k = 0; k < samples.size(); ++k) {
            int wr = wm.row_of_sample[samples[k]];
            if (wr < 0)
                return R::failure("white reference '" + o.white_reference + "': no photo for " +
                                  describe_sample(m.plan, samples[k]) + " (" +
                                  table->where(table->rows[rows[k]]) + ")");
            white_rows.push_back(wr);
        }
    }

    // With a white reference in the same fixture, the markers are found in
    // its photos (exposed for the white, they show the board and markers
    // well, where a glinting sample's exposure may not) and the same corners
    // rectify both photos, so that the ratio compares the same points.
    std::vector<std::vector<float>> tiles, white_tiles;
    std::vector<std::array<Point2, 4>> white_corners, corners;
    if (white)
        if (Status st = tiles_of(*white, white_rows, o, *color, white_tiles,
                                 "importing " + std::to_string(rows.size()) + " white-reference photos", {},
                                 white_corners);
            !st)
            return R::failure(st.error());
    const bool share = white && o.geometry.mode == TileGeometry::Mode::markers;
    if (Status st =
            tiles_of(*table, rows, o, *color, tiles, "importing " + std::to_string(rows.size()) + " photos",
                     share ? white_corners : std::vector<std::array<Point2, 4>>{}, corners);
        !st)
        return R::failure(st.error());

    DatasetHeader header;
    header.plan = m.plan.options;
    header.tile_width = header.tile_height = o.tile_size;
    header.tile_size_mm = o.tile_mm;
    header.source = "import images " + fs::path(table->path).filename().string();
    auto d = make_empty_dataset(header);
    if (!d) return R::failure(d.error());
    const size_t texels = size_t(o.tile_size) * o.tile_size * 3;

    if (white) {
        // A white Lambertian of albedo A has BRDF A / pi: the sample's BRDF is
        // its ratio to the white at the same pixel, times A / pi. Irradiance
        // falloff, the light's colour and the lens cancel in the ratio.
        if (Status st = check_white_reference(m.plan, samples, tiles, white_tiles, o.white_albedo,
                                              [&](size_t k) {
                                                  const Row& wr = white->rows[white_rows[k]];
                                                  return white->where(wr) + " (photo '" + wr.file + "')";
                                              });
            !st)
            return R::failure(st.error());
        const float scale = float(o.white_albedo / kPi);
        for (size_t k = 0; k < samples.size(); ++k) {
            const std::vector<float>& wt = white_tiles[k];
            float* dst = d->texel(samples[k], 0, 0);
            for (size_t i = 0; i < texels; ++i) {
                if (!(wt[i] > 0.f)) {
                    const Row& wr = white->rows[white_rows[k]];
                    return R::failure("white reference " + white->where(wr) + " (photo '" + wr.file +
                                      "'): black at texel " + std::to_string(i / 3) + " of the tile");
                }
                dst[i] = tiles[k][i] / wt[i] * scale;
            }
        }
    } else {
        const float scale = float(o.calibration > 0.0 ? o.calibration : 1.0);
        if (!(o.calibration > 0.0))
            log_info("no white reference or calibration factor: the photos are taken as BRDF x exposure");
        for (size_t k = 0; k < samples.size(); ++k) {
            float* dst = d->texel(samples[k], 0, 0);
            for (size_t i = 0; i < texels; ++i) dst[i] = tiles[k][i] * scale;
        }
    }

    if (m.missing > 0) {
        // Fill each missing sample from the nearest photographed one.
        const Representation rep = m.plan.options.representation;
        std::string names;
        int named = 0;
        for (size_t s = 0; s < m.row_of_sample.size(); ++s) {
            if (m.row_of_sample[s] >= 0) continue;
            const Sample& p = m.plan.samples[s];
            PairKey ks = key_of(p.theta_i, p.phi_i, p.theta_v, p.phi_v, rep);
            int nearest = samples[0];
            double best = -2.0;
            for (int c : samples) {
                const Sample& q = m.plan.samples[c];
                double sim = similarity(ks, key_of(q.theta_i, q.phi_i, q.theta_v, q.phi_v, rep),
                                        rep != Representation::btf);
                if (sim > best) best = sim, nearest = c;
            }
            std::copy_n(d->texel(nearest, 0, 0), texels, d->texel(int(s), 0, 0));
            if (named++ < 5) names += (named > 1 ? "; " : "") + describe_sample(m.plan, int(s));
        }
        log_warning("table '" + table->path + "': " + std::to_string(m.missing) +
                    " samples filled from the nearest photographed: " + names + (named > 5 ? "; ..." : ""));
    }
    if (m.plan.options.representation == Representation::btf)
        d->header.specular = fit_btf_specular(*d, nullptr);
    return d;
}

// UTIA's names: tl{theta_i}_pl{phi_i}_tv{theta_v}_pv{phi_v}, three digits each.
bool parse_utia_name(const std::string& name, Row& row)
{
    int ti, pi, tv, pv;
    char ext[8] = {0};
    if (std::sscanf(name.c_str(), "tl%3d_pl%3d_tv%3d_pv%3d.%7s", &ti, &pi, &tv, &pv, ext) != 5) return false;
    std::string e = lower(ext);
    if (e != "png" && e != "exr") return false;
    row.theta_i = ti, row.phi_i = pi, row.theta_v = tv, row.phi_v = pv;
    // PNG in sRGB, EXR in CIE XYZ (D65): the UTIA database's conventions.
    row.color_space = e == "png" ? "srgb" : "xyz";
    return true;
}

}  // namespace

Result<Dataset> import_utia(const std::string& dir, const UtiaOptions& u)
{
    using R = Result<Dataset>;
    std::error_code ec;
    if (!fs::is_directory(dir, ec)) return R::failure("UTIA folder '" + dir + "': not a folder");
    Table table;
    table.path = dir;
    std::vector<std::string> names;
    for (auto it = fs::recursive_directory_iterator(dir, ec); !ec && it != fs::recursive_directory_iterator();
         it.increment(ec))
        if (it->is_regular_file()) names.push_back(it->path().string());
    if (ec) return R::failure("UTIA folder '" + dir + "': " + ec.message());
    std::sort(names.begin(), names.end());
    for (const auto& path : names) {
        Row row;
        if (!parse_utia_name(fs::path(path).filename().string(), row)) continue;
        row.number = int(table.rows.size()) + 1;
        row.file = path;
        if (row.theta_i > 90 || row.theta_v > 90 || row.phi_i >= 360 || row.phi_v >= 360)
            return R::failure("UTIA folder '" + dir + "': image '" + path + "': angles out of range");
        table.rows.push_back(row);
    }
    if (table.rows.empty())
        return R::failure("UTIA folder '" + dir + "': no images named tlTTT_plPPP_tvTTT_pvPPP.png|.exr");
    auto color = ColorConverter::open(u.color);
    if (!color) return R::failure(color.error());
    // The tile is the whole image, at its own size.
    auto first = read_photo(table.rows[0].file, *color, table.rows[0].color_space);
    if (!first) return R::failure("UTIA folder '" + dir + "': " + first.error());
    ImportImagesOptions o;
    o.plan = PlanOptions::paper_defaults(Representation::btf);
    o.tolerance_deg = u.tolerance_deg;
    o.color = u.color;
    o.geometry.mode = TileGeometry::Mode::whole;
    o.tile_size = std::max(first->width, first->height);
    o.tile_mm = u.tile_mm;
    o.calibration = u.scale;
    o.threads = u.threads;
    return import_table(table, o, *color);
}

Result<std::vector<std::string>> table_files(const std::string& path)
{
    auto table = read_table(path);
    if (!table) return Result<std::vector<std::string>>::failure(table.error());
    std::vector<std::string> files;
    for (const Row& r : table->rows) files.push_back(r.file);
    return files;
}

Result<Dataset> import_images(const ImportImagesOptions& o)
{
    using R = Result<Dataset>;
    if (o.tile_size < 1 || o.tile_size > 4096) return R::failure("tile size must lie in 1..4096 px");
    if (!(o.tolerance_deg > 0.0)) return R::failure("the matching tolerance must be positive");
    if (o.geometry.mode == TileGeometry::Mode::unset)
        return R::invalid("table '" + o.table +
                          "': no rectification: give --markers auto, --crop X,Y,W,H or --corners to find the "
                          "tile in each photo, or --whole-photo to average the whole photo as the tile");
    if (!o.white_reference.empty() && !(o.white_albedo > 0.0 && o.white_albedo <= 1.0))
        return R::failure("the white reference's albedo must lie in (0, 1]");
    auto color = ColorConverter::open(o.color);
    if (!color) return R::failure(color.error());
    if (!o.color.color_space.empty())
        if (auto cs = color->resolve(o.color.color_space); !cs)
            return R::failure("option --color-space: " + cs.error());
    log_debug("OCIO config: " + color->source());
    auto table = read_table(o.table);
    if (!table) return R::failure(table.error());
    return import_table(*table, o, *color);
}

}  // namespace ecoat
