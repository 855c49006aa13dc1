// ecoat/lookup.h — the paper's interpolation over a dataset (docs/design.md), and the
// same interface over a procedural model (`synth:NAME`, the ground truth).
//
// Queries take wi (towards the light) and wv (towards the camera) in the local
// frame of angles.h, and a tile position (u, v) that wraps. Texel (x, y) of a
// W x H tile has its centre at ((x + 0.5) / W, (y + 0.5) / H); the OSL shader
// osl/ecoat_coating.osl follows exactly the same rules.
#pragma once

#include <array>
#include <memory>
#include <optional>
#include <span>
#include <string>

#include "ecoat/coating_model.h"
#include "ecoat/dataset.h"

namespace ecoat {

/// How a dataset is looked up; the defaults follow the file.
struct LookupOptions {
    /// BTF only: the specular fix (replaced specular samples plus the lobe).
    /// automatic: on when the file stores a fitted lobe.
    enum class SpecularFix { automatic, on, off } specular_fix = SpecularFix::automatic;
    std::optional<double> specular_k, specular_alpha;  ///< override the file's lobe
    std::optional<Rgb> specular_color;
    /// synth:NAME only: overrides of the preset's parameters, and the pixel
    /// (tile units, 0: a point) each query averages over, as a dataset of
    /// 1 / model_pixel px tiles records it.
    ModelParameters model_parameters;
    double model_pixel = 0.0;

    /// The lobe and whether the fix is on, for a dataset header.
    SpecularLobe resolve(const DatasetHeader& header) const;
};

struct LookupQuery {
    Vec3 wi, wv;
    double u = 0.0, v = 0.0;
};

class Evaluator {
public:
    virtual ~Evaluator() = default;
    /// BRDF (1/sr); zero when either direction lies below the surface.
    virtual Rgb evaluate(const LookupQuery& q) const = 0;
    /// Many at once (results[k] for queries[k]); an evaluator may overlap
    /// their memory reads.
    virtual void evaluate_many(std::span<const LookupQuery> queries, std::span<Rgb> results) const
    {
        for (size_t k = 0; k < queries.size() && k < results.size(); ++k) results[k] = evaluate(queries[k]);
    }
};

/// Interpolates a dataset: multilinear over the varying half-difference axes
/// (theta_h in its square-root index), renormalised over captured cells, the
/// nearest captured cell where none is near; bilinear and wrapping in space.
class DatasetEvaluator final : public Evaluator {
public:
    explicit DatasetEvaluator(std::shared_ptr<const Dataset> dataset, const LookupOptions& options = {});
    Rgb evaluate(const LookupQuery& q) const override;
    /// Works out each query's images before it reads the last one's, so that
    /// their cache misses overlap the next query's arithmetic.
    void evaluate_many(std::span<const LookupQuery> queries, std::span<Rgb> results) const override;
    /// The same, at given half-difference angles (degrees).
    Rgb evaluate_half_diff(const HalfDiffDeg& a, double u, double v) const;
    const Dataset& dataset() const { return *dataset_; }

private:
    /// The bilinear step in a tile at (u, v), wrapping: the same for every
    /// image of a lookup, so it is worked out once.
    struct Spatial {
        std::array<size_t, 4> offset{};  ///< floats from the tile's start: (x0,y0) (x1,y0) (x0,y1) (x1,y1)
        double ax = 0.0, ay = 0.0;       ///< fractions along x and y
    };
    Spatial spatial_step(double u, double v) const;
    const float* tile(int slot) const;
    static Rgb spatial(const float* tile, const Spatial& st);
    static void prefetch(const float* tile, const Spatial& st);
    /// The weighted sum of `n` tiles' bilinear values at one step, and the weights' sum.
    struct Blend {
        double rgb[3] = {0, 0, 0};
        double weight = 0.0;
    };
    static Blend blend(const float* const* tiles, const double* weights, int n, const Spatial& st);
    /// What one query reads: its images (prefetched when planned), their
    /// weights and bilinear step, and what is added after (the BTF's lobe).
    struct Reads {
        const float* tiles[16];
        double weights[16];
        int found = 0;
        Spatial st;
        Rgb lobe;
    };
    // Each fills `r` (found and lobe reset first).
    void plan(const LookupQuery& q, Reads& r) const;
    void plan_half_diff(const HalfDiffDeg& a, double u, double v, Reads& r) const;
    void plan_btf(const LookupQuery& q, Reads& r) const;
    void plan_mapped(const LookupQuery& q, Reads& r) const;
    static Rgb read(const Reads& r);
    std::shared_ptr<const Dataset> dataset_;
    SpecularLobe lobe_;             ///< enabled: the specular fix is on (BTF)
    std::vector<int> shown_slot_;   ///< BTF: slot whose values each slot shows
    std::array<int, 4> varying_{};  ///< the grid's axes with more than one sample, in order
    std::array<int, 4> stride_{};   ///< cells between neighbours along each of those axes
    int varying_count_ = 0;
    HalfDiffWanted wanted_;  ///< the angles the grid varies, beyond theta_h
};

/// The exact model; with `pixel` > 0 (tile units) each query is the mean over
/// a pixel of that pitch, as a camera records it.
class ModelEvaluator final : public Evaluator {
public:
    explicit ModelEvaluator(std::shared_ptr<const CoatingModel> model, double pixel = 0.0)
        : model_(std::move(model)), pixel_(pixel)
    {
    }
    Rgb evaluate(const LookupQuery& q) const override
    {
        return pixel_ > 0.0 ? model_->brdf_pixel(q.u, q.v, pixel_, q.wi, q.wv)
                            : model_->brdf(q.u, q.v, q.wi, q.wv);
    }

private:
    std::shared_ptr<const CoatingModel> model_;
    double pixel_ = 0.0;
};

/// A BTF's slot whose values each slot (light i, camera v: i * 81 + v) shows:
/// with the specular fix on (`lobe`, LookupOptions::resolve's),
/// btf_specular_replacement(); else each its own. The lookup, the pack's cell
/// table and Native's fit all read it here.
std::vector<int> btf_shown_slots(const SamplingPlan& plan, const SpecularLobe& lobe);

/// Opens "synth:NAME" (a preset, exact) or a dataset file.
Result<std::shared_ptr<const Evaluator>> open_evaluator(const std::string& spec, std::uint64_t seed = 1,
                                                        const LookupOptions& options = {});

/// Fits the BTF specular fix's lobe (docs/design.md). With `truth`, against the
/// model near the highlight (what the fixed BTF misses there); without, against
/// the data: the excess of near-specular samples over the same light's
/// off-specular level.
SpecularLobe fit_btf_specular(const Dataset& dataset, const CoatingModel* truth);

/// Evaluates many queries, spread over `threads` threads (0: all cores).
void evaluate_batch(const Evaluator& evaluator, std::span<const LookupQuery> queries, std::span<Rgb> results,
                    int threads = 0);

}  // namespace ecoat
