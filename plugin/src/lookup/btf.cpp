#include "ecoat/btf.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "ecoat/plan.h"

namespace ecoat {

namespace {

struct PlanePoint {
    double x, y;
};

PlanePoint to_plane(double theta_deg, double phi_deg)
{
    return {theta_deg * std::cos(phi_deg * kDegToRad), theta_deg * std::sin(phi_deg * kDegToRad)};
}

const std::vector<PlanePoint>& ring_points()
{
    static const std::vector<PlanePoint> points = [] {
        std::vector<PlanePoint> p;
        for (const auto& d : btf_ring_directions()) p.push_back(to_plane(d.theta, d.phi));
        return p;
    }();
    return points;
}

}  // namespace

BtfNeighbours btf_neighbours(Vec3 w)
{
    // The query on the rings' plane: its elevation (to 90) as the radius,
    // along its azimuth. That is to_plane(spherical_angles_deg(w)), read off
    // w itself: no arc tangent, sine or cosine. The arc cosine is the
    // library's: a ring direction is its own neighbour with weight 1 exactly.
    w = normalize(w);
    const double rho = std::sqrt(w.x * w.x + w.y * w.y);
    const double radius = std::min(std::acos(clamp_unit(w.z)) * kRadToDeg, 90.0);
    const PlanePoint q =
        rho < 1e-12 ? PlanePoint{radius, 0.0} : PlanePoint{radius * w.x / rho, radius * w.y / rho};
    const auto& pts = ring_points();
    // The three closest, ties to the lower index. Rings are visited from the
    // query's radius outwards, and a ring whose radius lies farther from the
    // query's than the third found is skipped: none of its points could
    // enter. Ranking by (distance, index) keeps the result that of a search
    // over all 81 in index order.
    std::array<int, 3> best{-1, -1, -1};
    std::array<double, 3> dist{std::numeric_limits<double>::infinity(),
                               std::numeric_limits<double>::infinity(),
                               std::numeric_limits<double>::infinity()};
    auto before = [&](double d2, int k, int j) { return d2 < dist[j] || (d2 == dist[j] && k < best[j]); };
    const int rings = int(kBtfRingAzimuths.size());
    // Each ring's first direction.
    static constexpr auto start = [] {
        std::array<int, kBtfRingAzimuths.size() + 1> first{};
        for (size_t r = 0; r < kBtfRingAzimuths.size(); ++r) first[r + 1] = first[r] + kBtfRingAzimuths[r];
        return first;
    }();
    const int nearest_ring = std::clamp(int(std::floor(radius / kBtfRingStepDeg + 0.5)), 0, rings - 1);
    for (int step = 0; step < 2 * rings; ++step) {
        const int ring = step % 2 == 0 ? nearest_ring + step / 2 : nearest_ring - (step + 1) / 2;
        if (ring < 0 || ring >= rings) continue;
        const double gap = kBtfRingStepDeg * ring - radius;
        if (gap * gap > dist[2]) continue;
        for (int k = start[ring]; k < start[ring + 1]; ++k) {
            double d2 = (pts[k].x - q.x) * (pts[k].x - q.x) + (pts[k].y - q.y) * (pts[k].y - q.y);
            for (int j = 0; j < 3; ++j)
                if (before(d2, k, j)) {
                    for (int m = 2; m > j; --m) {
                        dist[m] = dist[m - 1];
                        best[m] = best[m - 1];
                    }
                    dist[j] = d2;
                    best[j] = k;
                    break;
                }
        }
    }
    BtfNeighbours out;
    out.index = best;
    const PlanePoint a = pts[best[0]], b = pts[best[1]], c = pts[best[2]];
    double det = (b.y - c.y) * (a.x - c.x) + (c.x - b.x) * (a.y - c.y);
    if (std::fabs(det) < 1e-9) {
        out.weight = {1.0, 0.0, 0.0};
        return out;
    }
    double wa = ((b.y - c.y) * (q.x - c.x) + (c.x - b.x) * (q.y - c.y)) / det;
    double wb = ((c.y - a.y) * (q.x - c.x) + (a.x - c.x) * (q.y - c.y)) / det;
    std::array<double, 3> w3{std::max(wa, 0.0), std::max(wb, 0.0), std::max(1.0 - wa - wb, 0.0)};
    double sum = w3[0] + w3[1] + w3[2];
    if (sum <= 0.0) w3 = {1.0, 0.0, 0.0}, sum = 1.0;
    for (int j = 0; j < 3; ++j) out.weight[j] = w3[j] / sum;
    return out;
}

int btf_mirror(int direction)
{
    const auto& dirs = btf_ring_directions();
    const RingDirection& d = dirs[direction];
    if (d.theta == 0.0) return direction;
    double target = wrap_degrees(d.phi + 180.0);
    for (int k = 0; k < kBtfDirections; ++k)
        if (dirs[k].theta == d.theta && std::fabs(std::remainder(dirs[k].phi - target, 360.0)) < 1e-9)
            return k;
    return direction;  // not reached: every ring has an even number of azimuths
}

std::vector<int> btf_specular_replacement()
{
    const auto& dirs = btf_ring_directions();
    std::vector<int> map(kBtfDirections * kBtfDirections);
    for (int s = 0; s < int(map.size()); ++s) map[s] = s;
    for (int i = 0; i < kBtfDirections; ++i) {
        int m = btf_mirror(i);
        Vec3 wm = direction_deg(dirs[m].theta, dirs[m].phi);
        int nearest = -1;
        double best = -2.0;
        for (int v = 0; v < kBtfDirections; ++v) {
            if (v == m) continue;
            double c = dot(wm, direction_deg(dirs[v].theta, dirs[v].phi));
            if (c > best + 1e-12) best = c, nearest = v;
        }
        map[i * kBtfDirections + m] = i * kBtfDirections + nearest;
    }
    return map;
}

Rgb SpecularLobe::evaluate(Vec3 wi, Vec3 wv) const
{
    if (!enabled || k <= 0.0 || wi.z <= 0.0 || wv.z <= 0.0) return {};
    wi = normalize(wi);
    wv = normalize(wv);
    Vec3 r = 2.0 * wi.z * Vec3{0, 0, 1} - wi;
    double rv = std::max(0.0, dot(r, wv));
    if (rv <= 0.0) return {};
    Vec3 h = normalize(wi + wv);
    double m = 1.0 - std::max(0.0, dot(h, wv));
    double w = m * m * m * m * m;
    double lobe = k * std::pow(rv, alpha);
    return {float(lobe * ((1 - w) * color.r + w)), float(lobe * ((1 - w) * color.g + w)),
            float(lobe * ((1 - w) * color.b + w))};
}

}  // namespace ecoat

namespace ecoat {

namespace {

// Solves the 4 x 4 system m x = r by Gaussian elimination with pivoting.
bool solve4(std::array<std::array<double, 4>, 4> m, std::array<double, 4> r, std::array<double, 4>& x)
{
    for (int c = 0; c < 4; ++c) {
        int p = c;
        for (int k = c + 1; k < 4; ++k)
            if (std::fabs(m[k][c]) > std::fabs(m[p][c])) p = k;
        if (std::fabs(m[p][c]) < 1e-300) return false;
        std::swap(m[p], m[c]);
        std::swap(r[p], r[c]);
        for (int k = c + 1; k < 4; ++k) {
            double f = m[k][c] / m[c][c];
            for (int j = c; j < 4; ++j) m[k][j] -= f * m[c][j];
            r[k] -= f * r[c];
        }
    }
    for (int c = 3; c >= 0; --c) {
        double s = r[c];
        for (int j = c + 1; j < 4; ++j) s -= m[c][j] * x[j];
        x[c] = s / m[c][c];
    }
    return true;
}

}  // namespace

SpecularLobe fit_specular_lobe(const std::vector<LobeSample>& samples)
{
    SpecularLobe best;
    double best_error = std::numeric_limits<double>::infinity();
    for (double alpha = 1.0; alpha <= 1e4; alpha *= 1.12) {
        // Unknowns: a_r, a_g, a_b (= k c_s) and k; residual_c = A a_c + B k.
        std::array<std::array<double, 4>, 4> m{};
        std::array<double, 4> r{};
        std::vector<std::array<double, 2>> basis;
        basis.reserve(samples.size());
        for (const auto& s : samples) {
            SpecularLobe unit{1.0, {0.f, 0.f, 0.f}, alpha, true};
            // With c_s = 0 the lobe is k w (R.V)^alpha; with c_s = 1 it is k (R.V)^alpha.
            double with_w = unit.evaluate(s.wi, s.wv).r;
            unit.color = {1.f, 1.f, 1.f};
            double full = unit.evaluate(s.wi, s.wv).r;
            double a = full - with_w, b = with_w;
            basis.push_back({a, b});
            const float res[3] = {s.residual.r, s.residual.g, s.residual.b};
            for (int c = 0; c < 3; ++c) {
                m[c][c] += a * a;
                m[c][3] += a * b;
                m[3][c] += a * b;
                m[3][3] += b * b;
                r[c] += a * res[c];
                r[3] += b * res[c];
            }
        }
        std::array<double, 4> x{};
        if (!solve4(m, r, x)) continue;
        double k = std::max(x[3], 0.0);
        if (k <= 0.0) continue;
        std::array<double, 3> cs{std::max(x[0] / k, 0.0), std::max(x[1] / k, 0.0), std::max(x[2] / k, 0.0)};
        double error = 0.0;
        for (size_t n = 0; n < samples.size(); ++n) {
            const float res[3] = {samples[n].residual.r, samples[n].residual.g, samples[n].residual.b};
            for (int c = 0; c < 3; ++c) {
                double e = basis[n][0] * k * cs[c] + basis[n][1] * k - res[c];
                error += e * e;
            }
        }
        if (error < best_error) {
            best_error = error;
            best = {k, {float(cs[0]), float(cs[1]), float(cs[2])}, alpha, true};
        }
    }
    return best;
}

}  // namespace ecoat
