// ecoat_contract.h — the constants the pack, the shader and the add-on share.
//
// One source for three languages: the OSL shader includes it, the C++ library
// includes it through plugin/include/ecoat/contract.h, and the add-on reads
// its #define lines (addon/ecoat/contract.py). So it holds only
// `#define ECOAT_NAME value` lines, the value an integer or a brace list of
// integers, and comments.
#ifndef ECOAT_CONTRACT_H
#define ECOAT_CONTRACT_H

// The pack's format: ecoat_pack.json's "format_version". A pack of another
// version is made again.
#define ECOAT_PACK_FORMAT_VERSION 9

// Atlas pages the shader addresses (its inputs atlas0 .. atlas15), and the
// default edge of a page in px (a page of half-float RGB stays at 100 MB and
// within every GPU's texture limits).
#define ECOAT_MAX_ATLAS_PAGES 16
#define ECOAT_DEFAULT_PAGE_SIZE 4096

// Lights the shader evaluates (its inputs light0_* .. light7_*).
#define ECOAT_MAX_LIGHTS 8

// How the samples lie along one axis of the half-difference grid
// (plugin/include/ecoat/plan.h, AxisKind).
#define ECOAT_AXIS_FIXED 0
#define ECOAT_AXIS_SQUARE_ROOT 1
#define ECOAT_AXIS_UNIFORM 2
#define ECOAT_AXIS_PERIODIC 3

// Light types and area shapes, as the add-on drives them into light*_type
// and light*_shape.
#define ECOAT_LIGHT_OFF 0
#define ECOAT_LIGHT_POINT 1
#define ECOAT_LIGHT_SUN 2
#define ECOAT_LIGHT_SPOT 3
#define ECOAT_LIGHT_AREA 4

#define ECOAT_SHAPE_SQUARE 0
#define ECOAT_SHAPE_RECTANGLE 1
#define ECOAT_SHAPE_DISK 2
#define ECOAT_SHAPE_ELLIPSE 3

// The BTF's ring layout (docs/design.md): rings at elevations 0, 15, .. 75 degrees
// with these many azimuths each, 81 directions in all.
#define ECOAT_BTF_RINGS 6
#define ECOAT_BTF_RING_STEP_DEG 15
#define ECOAT_BTF_RING_AZIMUTHS {1, 6, 12, 18, 20, 24}
#define ECOAT_BTF_DIRECTIONS 81

// Each tile sits in its atlas page with at least this many texels of its own
// wrapped edges around it, so that one bilinear texture() read between any
// two texels of a tile, across its edge too, never touches a neighbouring
// tile. Packs with MIP-filtered lookups (the pack's atlas_mip) use half a
// tile instead (atlas_gutter_x, atlas_gutter_y).
#define ECOAT_ATLAS_GUTTER 1

// The world's light table (`ecoat world`): ECOAT_WORLD_TABLE_SIDE^2 directions
// drawn from the world's radiance, stratified in the order of its cumulative
// distribution; rows 0 .. SIDE-1 hold the unit directions (world space), rows
// SIDE .. 2 SIDE-1 the radiance over the pdf of each.
#define ECOAT_WORLD_TABLE_SIDE 64

// Randomize Tiles: the cells' points lie one in each square of a lattice of
// this many squares per tile along u and v (cells of about half a tile), in
// the shader and in the Native nodes alike.
#define ECOAT_RANDOM_CELLS_PER_TILE 2

#endif  // ECOAT_CONTRACT_H
