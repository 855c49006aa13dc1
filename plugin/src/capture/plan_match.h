// plan_match.h — internal to the capture importer: the sampling plan a table's
// photographs fill, and which photograph serves each plan sample.
#pragma once

#include <string>
#include <vector>

#include "capture/import_table.h"
#include "ecoat/capture.h"
#include "ecoat/plan.h"
#include "ecoat/result.h"

namespace ecoat::capture {

/// A plan and, for each of its samples, the table row that photographs it.
struct Matching {
    SamplingPlan plan;
    std::vector<int> row_of_sample;  ///< -1: missing
    std::vector<int> sample_of_row;  ///< -1: extra
    std::vector<std::string> extra_reason;
    int missing = 0, extras = 0;
};

/// Matches each plan sample to the closest row whose light and camera lie
/// within `tolerance_deg` of it (isotropic representations: up to a rotation
/// about the normal; all but BTF: light and camera swapped too).
Matching match(const SamplingPlan& plan, const Table& table, double tolerance_deg);

/// The plan `options.plan`, or without one the candidate (the paper's steps of
/// each representation and the steps the table's angles show) that the table
/// covers with the fewest samples missing, then the fewest photos left over.
/// Fails, naming the table, when no plan fits or samples are missing without
/// `allow_missing`.
Result<Matching> choose_plan(const Table& table, const ImportImagesOptions& options);

/// Of the `photographed` samples, the one nearest to sample `s` (as match
/// compares pairs): what fills a missing sample.
int nearest_photographed(const SamplingPlan& plan, const std::vector<int>& photographed, int s);

/// "bivariate-isotropic (steps theta_h 5, ...; max elevation 75)", for messages.
std::string describe_plan(const PlanOptions& options);
/// "sample 12 (theta_i 30.00, phi_i 0.00, ...)", for messages.
std::string describe_sample(const SamplingPlan& plan, int s);

}  // namespace ecoat::capture
