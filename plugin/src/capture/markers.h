// markers.h — internal to the capture importer: the tile found from the four
// fiducial markers of the capture layout (ecoat/capture.h) in a photograph.
#pragma once

#include <array>

#include "capture/capture_io.h"
#include "ecoat/result.h"

namespace ecoat::capture {

/// The four markers' centres (px), in the layout's order (-,-), (+,-), (+,+),
/// (-,+): the darkness-weighted centroids of four dark blobs of one size with
/// one solid among them. Fails when the photo is black or no such four exist.
Result<std::array<Point2, 4>> find_markers(const Photo& photo);

/// The tile's corners (px; u,v = 0,0; 1,0; 1,1; 0,1) from the markers'
/// centres: the homography from the layout (markers at ±kMarkerCentre) to the
/// photo, applied to ±0.5.
Result<std::array<Point2, 4>> tile_corners_from_markers(const std::array<Point2, 4>& markers);

}  // namespace ecoat::capture
