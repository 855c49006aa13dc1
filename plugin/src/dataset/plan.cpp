// Sampling plans for the five representations (docs/design.md).
#include "ecoat/plan.h"

#include <array>
#include <cmath>
#include <limits>
#include <optional>
#include <sstream>

#include "ecoat/angles.h"
#include "ecoat/log.h"

namespace ecoat {

namespace {

constexpr double kAngleEps = 1e-9;

// A value as a message shows it: 100, 0.001, nan (not 100.000000).
std::string number(double v)
{
    std::ostringstream m;
    m << v;
    return m.str();
}

struct NamedRepresentation {
    Representation value;
    std::string_view name;
};
constexpr NamedRepresentation kRepresentations[] = {
    {Representation::btf, "btf"},
    {Representation::isotropic, "isotropic"},
    {Representation::bivariate_isotropic, "bivariate-isotropic"},
    {Representation::anisotropic, "anisotropic"},
    {Representation::bivariate_anisotropic, "bivariate-anisotropic"},
};

// Samples k * step < range (k = 0, 1, ...): range / step when the step
// divides the range, else the next whole number (the paper's 4, 8 and 14
// degree steps do not divide 90). With `must_divide` (the periodic phi_h,
// whose last step must close the circle) an uneven step is refused. The count
// is bounded before it is converted to int: a step of 1e-9 would overflow it.
Result<int> steps_in(double range, double step, std::string_view field, bool must_divide = false)
{
    std::ostringstream msg;
    msg << field << ": step " << step;
    if (!(step > 0.0) || !std::isfinite(step) || step > range) {
        msg << " must be a positive number of degrees up to " << range;
        return Result<int>::failure(msg.str());
    }
    double n = range / step;
    if (n > kMaxAxisSamples + 0.5) {
        msg << " degrees gives " << n << " samples over " << range << " degrees, more than the "
            << kMaxAxisSamples << " a plan allows";
        return Result<int>::failure(msg.str());
    }
    double rounded = std::round(n);
    if (std::fabs(n - rounded) <= 1e-6) return static_cast<int>(rounded);
    if (!must_divide) return static_cast<int>(std::ceil(n));
    msg << " degrees must divide " << range << " degrees into a whole number of steps";
    return Result<int>::failure(msg.str());
}

Sample sample_from_directions(Vec3 wi, Vec3 wv)
{
    Sample s;
    SphericalDeg i = spherical_angles_deg(wi), v = spherical_angles_deg(wv);
    HalfDiffDeg hd = half_diff_from_directions(wi, wv);
    s.theta_i = i.theta;
    s.phi_i = i.phi;
    s.theta_v = v.theta;
    s.phi_v = v.phi;
    s.theta_h = hd.theta_h;
    s.theta_d = hd.theta_d;
    s.phi_h = hd.phi_h;
    s.phi_d = hd.phi_d;
    return s;
}

bool on_or_above_horizon(const Sample& s)
{
    return s.theta_i <= 90.0 + kAngleEps && s.theta_v <= 90.0 + kAngleEps;
}

bool within_device(const Sample& s, double max_elevation)
{
    return s.theta_i <= max_elevation + kAngleEps && s.theta_v <= max_elevation + kAngleEps;
}

// For every cell the captured cell nearest in index space (squared Euclidean
// distance, phi_h wrapping), ties to the lower slot. Squared distance is a sum
// over axes, so the search runs one axis at a time: after the pass along axis
// k each cell holds the best (distance, slot) over the captured cells that
// differ from it in axes 0..k only. Each pass looks outwards along a line and
// stops once the offset alone exceeds the best distance, so the whole fill
// costs about cells x the typical gap, not cells x captured cells.
void fill_nearest_slots(SamplingPlan& plan)
{
    const AngularGrid& g = plan.grid;
    const int counts[4] = {g.theta_h.count, g.theta_d.count, g.phi_d.count, g.phi_h.count};
    const bool periodic[4] = {false, false, false, g.phi_h.kind == AxisKind::periodic};
    const size_t cells = size_t(g.cell_count());
    constexpr long long kNone = std::numeric_limits<long long>::max();
    std::vector<long long> dist(cells, kNone);
    std::vector<int> slot(plan.cell_slot);
    for (size_t c = 0; c < cells; ++c)
        if (slot[c] >= 0) dist[c] = 0;

    std::vector<long long> line_dist;
    std::vector<int> line_slot;
    size_t stride = cells;
    for (int axis = 0; axis < 4; ++axis) {
        const int n = counts[axis];
        stride /= size_t(n);  // cells between neighbours along this axis
        if (n == 1) continue;
        line_dist.resize(n);
        line_slot.resize(n);
        const int reach = periodic[axis] ? n / 2 : n - 1;
        for (size_t base = 0; base < cells; ++base) {
            if ((base / stride) % size_t(n) != 0) continue;  // one line per start cell
            for (int k = 0; k < n; ++k) {
                line_dist[k] = dist[base + size_t(k) * stride];
                line_slot[k] = slot[base + size_t(k) * stride];
            }
            for (int x = 0; x < n; ++x) {
                long long best = line_dist[x];
                int best_slot = line_slot[x];
                for (int r = 1; r <= reach && (best == kNone || (long long)r * r <= best); ++r) {
                    const int ys[2] = {x - r, x + r};
                    for (int y : ys) {
                        if (periodic[axis])
                            y = (y + n) % n;
                        else if (y < 0 || y >= n)
                            continue;
                        if (line_dist[y] == kNone) continue;
                        long long d = line_dist[y] + (long long)r * r;
                        if (d < best || (d == best && line_slot[y] < best_slot)) {
                            best = d;
                            best_slot = line_slot[y];
                        }
                    }
                }
                dist[base + size_t(x) * stride] = best;
                slot[base + size_t(x) * stride] = best_slot;
            }
        }
    }
    plan.nearest_slot = std::move(slot);
}

Result<AngularGrid> make_grid(const PlanOptions& o)
{
    AngularGrid g;
    auto fail = [](const std::string& m) { return Result<AngularGrid>::failure(m); };
    auto nh = steps_in(90.0, o.step_theta_h, "step_theta_h");
    if (!nh) return fail(nh.error());
    auto nd = steps_in(90.0, o.step_theta_d, "step_theta_d");
    if (!nd) return fail(nd.error());
    auto npd = steps_in(90.0, o.step_phi_d, "step_phi_d");  // checks the step
    if (!npd) return fail(npd.error());
    auto nph = steps_in(360.0, o.step_phi_h, "step_phi_h", true);
    if (!nph) return fail(nph.error());

    Axis sqrt_theta_h{AxisKind::square_root, *nh, o.step_theta_h, 0.0};
    Axis uniform_theta_d{AxisKind::uniform, *nd, o.step_theta_d, 0.0};
    // phi_d samples over the folded [0, 90], both ends included where the step divides it.
    const int phi_d_count = int(std::floor(90.0 / o.step_phi_d + 1e-6)) + 1;
    Axis fixed_phi_d_90{AxisKind::fixed, 1, 0.0, o.phi_d};
    Axis fixed_zero{AxisKind::fixed, 1, 0.0, 0.0};
    Axis periodic_phi_h{AxisKind::periodic, *nph, o.step_phi_h, 0.0};

    switch (o.representation) {
        case Representation::isotropic:
            g = {sqrt_theta_h, uniform_theta_d, Axis{AxisKind::uniform, phi_d_count, o.step_phi_d, 0.0},
                 fixed_zero};
            break;
        case Representation::bivariate_isotropic:
            g = {sqrt_theta_h, uniform_theta_d, fixed_phi_d_90, fixed_zero};
            break;
        case Representation::anisotropic:
            g = {sqrt_theta_h, uniform_theta_d, fixed_phi_d_90, periodic_phi_h};
            break;
        case Representation::bivariate_anisotropic: {
            // Light and camera together: theta_h is sampled uniformly over the
            // half-open range [0, max_elevation), the reading that gives the
            // paper's 15 x 24 = 360 images at 5 / 15 degrees.
            int count = static_cast<int>(std::ceil(o.max_elevation / o.step_theta_h - 1e-9));
            g = {Axis{AxisKind::uniform, std::max(count, 1), o.step_theta_h, 0.0}, fixed_zero, fixed_phi_d_90,
                 periodic_phi_h};
            break;
        }
        case Representation::btf:
            break;
    }
    // Each axis is bounded, their product not yet: 4 tables of int per cell
    // and the loop over cells below must stay within a budget.
    const double cells = double(g.theta_h.count) * g.theta_d.count * g.phi_d.count * g.phi_h.count;
    if (cells > double(kMaxGridCells)) {
        std::ostringstream msg;
        msg << "step_theta_h, step_theta_d, step_phi_d, step_phi_h: the grid of " << g.theta_h.count << " x "
            << g.theta_d.count << " x " << g.phi_d.count << " x " << g.phi_h.count << " = " << cells
            << " cells exceeds the " << kMaxGridCells << " a plan allows";
        return fail(msg.str());
    }
    return g;
}

Sample half_diff_sample(const PlanOptions& o, const AngularGrid& g, int ih, int id, int ipd, int iph)
{
    double theta_h = g.theta_h.value(ih), phi_h = g.phi_h.value(iph);
    if (o.representation == Representation::bivariate_anisotropic) {
        // Light and camera at one elevation, `azimuth_separation` apart about
        // the half vector's azimuth: tan(theta_h) = tan(theta) cos(sep / 2).
        double half_sep = 0.5 * o.azimuth_separation * kDegToRad;
        double theta = std::atan(std::tan(theta_h * kDegToRad) / std::cos(half_sep));
        Vec3 wi = spherical_direction(theta, phi_h * kDegToRad + half_sep);
        Vec3 wv = spherical_direction(theta, phi_h * kDegToRad - half_sep);
        return sample_from_directions(wi, wv);
    }
    HalfDiffDeg a{theta_h, phi_h, g.theta_d.value(id), g.phi_d.value(ipd)};
    DirectionPair p = directions_from_half_diff(a);
    if (o.refraction_ior > 1.0) {
        // The grid lies inside the coat: the device's directions are outside.
        Vec3 wi, wv;
        if (p.wi.z <= 0.0 || p.wv.z <= 0.0 || !refract_out_of(p.wi, o.refraction_ior, wi) ||
            !refract_out_of(p.wv, o.refraction_ior, wv)) {
            Sample none;
            none.theta_i = none.theta_v = 180.0;  // below the horizon: not valid
            return none;
        }
        p = {wi, wv};
    }
    Sample s = sample_from_directions(p.wi, p.wv);
    // Keep the grid's own angles (exact) rather than the recomputed ones.
    s.theta_h = a.theta_h;
    s.phi_h = a.phi_h;
    s.theta_d = a.theta_d;
    s.phi_d = a.phi_d;
    return s;
}

}  // namespace

std::string plan_error_as_option(const std::string& message)
{
    // The leading "field[, field...]: " of make_sampling_plan's messages.
    static const char* const fields[] = {"step_theta_h",   "step_theta_d",      "step_phi_d",
                                         "step_phi_h",     "max_elevation",     "phi_d",
                                         "refraction_ior", "azimuth_separation"};
    const size_t colon = message.find(": ");
    if (colon == std::string::npos) return message;
    std::string options, rest = message.substr(0, colon);
    while (!rest.empty()) {
        const size_t comma = rest.find(", ");
        std::string field = rest.substr(0, comma);
        rest = comma == std::string::npos ? "" : rest.substr(comma + 2);
        bool known = false;
        for (const char* f : fields) known = known || field == f;
        if (!known) return message;
        for (char& c : field)
            if (c == '_') c = '-';
        options += (options.empty() ? "--" : ", --") + field;
    }
    return (options.find(',') == std::string::npos ? "option " : "options ") + options +
           message.substr(colon);
}

std::string_view representation_name(Representation r)
{
    for (const auto& n : kRepresentations)
        if (n.value == r) return n.name;
    return "unknown";
}

Result<Representation> parse_representation(std::string_view name)
{
    std::string key(name);
    for (char& c : key)
        if (c == '_') c = '-';
    for (const auto& n : kRepresentations)
        if (n.name == key) return n.value;
    std::string allowed;
    for (const auto& n : kRepresentations) allowed += (allowed.empty() ? "" : ", ") + std::string(n.name);
    return Result<Representation>::failure("unknown representation '" + std::string(name) +
                                           "' (allowed: " + allowed + ")");
}

bool is_half_difference(Representation r)
{
    return r != Representation::btf;
}

PlanOptions PlanOptions::paper_defaults(Representation r)
{
    PlanOptions o;
    o.representation = r;
    o.step_theta_h = 5.0;
    o.step_theta_d = r == Representation::isotropic ? 5.0 : 15.0;
    o.step_phi_d = 5.0;
    o.step_phi_h = 15.0;
    o.max_elevation = 75.0;
    return o;
}

double Axis::value(int k) const
{
    switch (kind) {
        case AxisKind::fixed:
            return fixed_value;
        case AxisKind::square_root: {
            double t = double(k) / double(count);
            return 90.0 * t * t;
        }
        case AxisKind::uniform:
        case AxisKind::periodic:
            return double(k) * step;
    }
    return 0.0;
}

const std::vector<RingDirection>& btf_ring_directions()
{
    static const std::vector<RingDirection> dirs = [] {
        std::vector<RingDirection> d;
        for (size_t ring = 0; ring < kBtfRingAzimuths.size(); ++ring)
            for (int k = 0; k < kBtfRingAzimuths[ring]; ++k)
                d.push_back({kBtfRingStepDeg * double(ring), 360.0 * k / kBtfRingAzimuths[ring]});
        return d;
    }();
    return dirs;
}

Result<SamplingPlan> make_sampling_plan(const PlanOptions& o)
{
    auto fail = [](const std::string& m) { return Result<SamplingPlan>::failure(m); };
    // Above zero as the header's 32-bit float too (1e-300 is 0 there).
    if (!(static_cast<float>(o.max_elevation) > 0.0f && o.max_elevation <= 90.0))
        return fail("max_elevation: " + number(o.max_elevation) + " degrees must lie in (0, 90]");
    if (o.refraction_ior != 0.0 &&
        (!(o.refraction_ior > 1.0 && o.refraction_ior < 4.0) || o.representation == Representation::btf))
        return fail("refraction_ior: " + number(o.refraction_ior) +
                    " must be 0 (off) or an index in (1, 4), for half-difference representations");
    if (!(o.phi_d >= 0.0 && o.phi_d <= 90.0))
        return fail("phi_d: " + number(o.phi_d) + " degrees must lie in [0, 90]");
    if (!(o.azimuth_separation >= 0.0 && o.azimuth_separation < 180.0))
        return fail("azimuth_separation: " + number(o.azimuth_separation) + " degrees must lie in [0, 180)");

    SamplingPlan plan;
    plan.options = o;

    if (o.representation == Representation::btf) {
        const auto& dirs = btf_ring_directions();
        for (const auto& di : dirs)
            for (const auto& dv : dirs)
                plan.samples.push_back(
                    sample_from_directions(direction_deg(di.theta, di.phi), direction_deg(dv.theta, dv.phi)));
        plan.grid_count = plan.valid_count = static_cast<int>(plan.samples.size());
        plan.cell_slot.resize(plan.samples.size());
        for (size_t k = 0; k < plan.cell_slot.size(); ++k) plan.cell_slot[k] = static_cast<int>(k);
        plan.nearest_slot = plan.cell_slot;
        return plan;
    }

    auto grid = make_grid(o);
    if (!grid) return fail(grid.error());
    plan.grid = *grid;
    const AngularGrid& g = plan.grid;
    plan.grid_count = g.cell_count();
    plan.cell_slot.assign(g.cell_count(), -1);

    // Large grids take a second or more: say how far along they are.
    std::optional<Progress> progress;
    if (g.cell_count() > 1'000'000)
        progress.emplace("planning " + std::to_string(g.cell_count()) + " grid cells", g.theta_h.count);
    for (int ih = 0; ih < g.theta_h.count; ++ih) {
        if (progress) progress->step(ih + 1);
        for (int id = 0; id < g.theta_d.count; ++id)
            for (int ipd = 0; ipd < g.phi_d.count; ++ipd)
                for (int iph = 0; iph < g.phi_h.count; ++iph) {
                    Sample s = half_diff_sample(o, g, ih, id, ipd, iph);
                    if (!on_or_above_horizon(s)) continue;
                    ++plan.valid_count;
                    if (!within_device(s, o.max_elevation)) continue;
                    int cell = g.cell_index(ih, id, ipd, iph);
                    // theta_d = 0: wi = wv = H whatever phi_d is; one image serves all.
                    if (g.theta_d.value(id) == 0.0 && ipd > 0) {
                        plan.cell_slot[cell] = plan.cell_slot[g.cell_index(ih, id, 0, iph)];
                        continue;
                    }
                    plan.cell_slot[cell] = static_cast<int>(plan.samples.size());
                    plan.samples.push_back(s);
                }
    }
    if (plan.samples.empty()) return fail("max_elevation: the plan captures no sample; raise it");
    fill_nearest_slots(plan);
    return plan;
}

}  // namespace ecoat
