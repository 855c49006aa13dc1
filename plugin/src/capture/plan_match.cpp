// plan_match.cpp — the plan a table fills and the photograph of each sample
// (see plan_match.h).
#include "capture/plan_match.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <optional>

#include "ecoat/angles.h"

namespace ecoat::capture {

namespace {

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

}  // namespace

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

int nearest_photographed(const SamplingPlan& plan, const std::vector<int>& photographed, int s)
{
    const Representation rep = plan.options.representation;
    auto key = [&](int k) {
        const Sample& p = plan.samples[size_t(k)];
        return key_of(p.theta_i, p.phi_i, p.theta_v, p.phi_v, rep);
    };
    const PairKey ks = key(s);
    int nearest = photographed[0];
    double best = -2.0;
    for (int c : photographed) {
        double sim = similarity(ks, key(c), rep != Representation::btf);
        if (sim > best) best = sim, nearest = c;
    }
    return nearest;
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

}  // namespace ecoat::capture
