// import_table.h — internal to the capture importer: the table of photographs
// (CSV or JSON; docs/captures.md), read with every row checked.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "capture/capture_io.h"
#include "ecoat/result.h"

namespace ecoat::capture {

/// One photograph of the table: angles in degrees in the frame of angles.h
/// (azimuths wrapped into [0, 360)), the file resolved against the table's folder.
struct Row {
    int number = 0;  ///< 1-based data row (the CSV header and the JSON wrapper not counted)
    std::string file;
    double theta_i = 0, phi_i = 0, theta_v = 0, phi_v = 0;
    double exposure = 1.0;
    bool has_corners = false;
    std::array<Point2, 4> corners{};  ///< px, the tile corners u,v = 0,0; 1,0; 1,1; 0,1
    std::string color_space;          ///< empty: the option's (UTIA names one per file type)
};

struct Table {
    std::string path;
    std::vector<Row> rows;
    /// "table 'PATH' row N", for messages.
    std::string where(const Row& r) const { return "table '" + path + "' row " + std::to_string(r.number); }
};

/// Reads a CSV or JSON table (ecoat/capture.h's import_images). Fails, naming
/// the table and the row, on a row without a file or with an angle, exposure
/// or corners that are not numbers in range, and on one light/camera pair
/// given twice with different files.
Result<Table> read_table(const std::string& path);

}  // namespace ecoat::capture
