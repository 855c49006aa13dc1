// markers.cpp — the fiducial markers in a photograph and the tile's corners
// from them (see markers.h).
#include "capture/markers.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "ecoat/capture.h"

namespace ecoat::capture {

namespace {

struct Blob {
    double area = 0.0;      // dark pixels
    double darkness = 0.0;  // sum of darkness weights (pixel units)
    double cx = 0.0, cy = 0.0;
    int x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // bounding box, inclusive
};

}  // namespace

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
    if (!homography(layout, markers, hm))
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

}  // namespace ecoat::capture
