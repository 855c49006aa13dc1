// ecoat/dataset.h — the measured-coating file: one OpenEXR image.
//
// Layout: the tiles of all captured samples side by side in an atlas, slot k
// at column k % atlas_columns, row k / atlas_columns, each tile_width x
// tile_height RGB half-float pixels. Slot order is the sampling plan's order,
// which the reader rebuilds from the angular grid stored in the header, so
// the file carries no table that could disagree with its own grid.
//
// Header attributes (all required; see kDatasetFormatVersion):
//   ecoat:format_version (int), ecoat:representation (string),
//   ecoat:step_theta_h, ecoat:step_theta_d, ecoat:step_phi_d, ecoat:step_phi_h,
//   ecoat:max_elevation, ecoat:azimuth_separation (float, degrees),
//   ecoat:slot_count, ecoat:tile_width, ecoat:tile_height, ecoat:atlas_columns (int),
//   ecoat:tile_size_mm (float), ecoat:colorspace (string, "lin_rec709"),
//   ecoat:quantity (string, "BRDF"), ecoat:units (string, "1/sr"),
//   ecoat:source (string, free text: where the data came from).
// Optional: ecoat:phi_d (float, the fixed phi_d of bivariate isotropic and the
//   anisotropic grids; 90 when absent); ecoat:refraction_ior (float, > 1: the
//   grid lies inside a clear coat of this index; 0 or absent: off).
// Optional, BTF only (the specular fix's lobe, docs/design.md): ecoat:specular_k,
//   ecoat:specular_color_r/g/b, ecoat:specular_alpha (float).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "ecoat/btf.h"
#include "ecoat/coating_model.h"
#include "ecoat/plan.h"
#include "ecoat/result.h"

namespace ecoat {

inline constexpr int kDatasetFormatVersion = 1;
inline constexpr const char* kDatasetColorspace = "lin_rec709";
inline constexpr const char* kDatasetQuantity = "BRDF";
inline constexpr const char* kDatasetUnits = "1/sr";

struct DatasetHeader {
    PlanOptions plan;
    int tile_width = 64, tile_height = 64;
    double tile_size_mm = 5.0;
    std::string source;
    SpecularLobe specular;  ///< BTF: the fitted lobe of the specular fix, if any
};

struct Dataset {
    DatasetHeader header;
    SamplingPlan plan;
    std::vector<float> texels;  ///< [slot][y][x][rgb], linear Rec.709, 1/sr

    int slot_count() const { return static_cast<int>(plan.samples.size()); }
    int atlas_columns() const;
    const float* texel(int slot, int x, int y) const
    {
        return texels.data() + ((size_t(slot) * header.tile_height + y) * header.tile_width + x) * 3;
    }
    float* texel(int slot, int x, int y)
    {
        return texels.data() + ((size_t(slot) * header.tile_height + y) * header.tile_width + x) * 3;
    }
};

/// An empty (black) dataset for a header: builds the plan, allocates texels.
Result<Dataset> make_empty_dataset(const DatasetHeader& header);

/// Samples a model at every captured direction and tile pixel centre
/// ((x + 0.5) / width, (y + 0.5) / height), spread over `threads` threads
/// (0: all cores), reporting progress.
Status fill_from_model(Dataset& dataset, const CoatingModel& model, int threads = 0);

/// Writes the dataset through OpenImageIO, to a temporary file first and then
/// renamed, so a failed write never leaves a half-written file at `path`.
Status write_dataset(const Dataset& dataset, const std::string& path);

/// Reads and checks a dataset file: header attributes, their consistency with
/// the image size and the grid, and every pixel (finite, non-negative).
Result<Dataset> read_dataset(const std::string& path);

/// Reads a dataset a few tiles at a time, so that memory stays proportional to
/// what a caller asks for, not to the whole file (packing thousands of images).
class DatasetReader {
public:
    /// Opens and checks the header; `layout()` then has the header and the plan
    /// but no texels.
    /// A path that is not a regular file (a folder, FIFO, /dev/zero) is refused
    /// before it is opened, and the header's grid is checked against the
    /// file's size and a memory budget before anything is planned or allocated.
    static Result<DatasetReader> open(const std::string& path);
    /// The same from a file held in memory (`data` must outlive the reader);
    /// `name` stands for the file in messages and should end in ".exr".
    static Result<DatasetReader> open_memory(const std::string& name, const void* data, size_t size);
    const Dataset& layout() const { return layout_; }
    /// The texels of slots [first, first + count), slot-major as in Dataset,
    /// every value checked; the message names the file, image and pixel.
    Status read_slots(int first, int count, std::vector<float>& out);

    DatasetReader(DatasetReader&&) noexcept;
    DatasetReader& operator=(DatasetReader&&) noexcept;
    ~DatasetReader();

private:
    DatasetReader();
    struct Input;  // the open image; OpenImageIO stays private to dataset.cpp
    static Result<DatasetReader> open_input(const std::string& path, std::unique_ptr<Input> input,
                                            std::uintmax_t file_size);
    std::string path_;
    Dataset layout_;
    std::unique_ptr<Input> input_;
};

}  // namespace ecoat
