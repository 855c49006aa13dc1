// ecoat_inputs.h — the Measured shader's inputs, the one list of them.
//
// The shader's parameter list and the structs it fills (osl/ecoat_coating.osl),
// the pack's manifest writer (plugin/src/pack/pack.cpp, through
// ecoat/shader_inputs.h) and the add-on's owner table (addon/ecoat/contract.py)
// all come from here. Plain preprocessor lines, so that OSL and C++ include
// it and Python reads it line by line.
//
// ECOAT_SHADER_INPUTS(X) lists X(type, name, default, owner, struct, member,
// help, metadata) per input:
//   type, name, default  the OSL parameter;
//   owner                who sets it: PACK (ecoat_pack.json's "shader_inputs"),
//                        PACK_FILE (the same, a file of the pack, made
//                        absolute by the add-on), LINKED (a node link in the
//                        material), ARTIST (the material's ecoat setting of
//                        the same name, by a driver), SCENE (the add-on, from
//                        the scene: sampling and the world);
//   struct, member       the field the shader copies it into (grid: EcoatGrid,
//                        fit: EcoatFit), or none, none where the body reads
//                        the parameter itself;
//   help                 the parameter's help text;
//   metadata             more OSL metadata, "(, int min = 1)", or "()".
// ECOAT_LIGHT_INPUTS(X, i) lists X(i, type, suffix, default, help, metadata)
// for light i's parameters light<i>_<suffix>, unrolled for each of the
// ECOAT_MAX_LIGHTS lights (Cycles drops array and struct parameters); the
// add-on drives them from the scene's lights.
#ifndef ECOAT_INPUTS_H
#define ECOAT_INPUTS_H

#define ECOAT_SHADER_INPUTS(X) \
    X(string, atlas0, "", PACK_FILE, grid, pages[0], "Atlas page 0 of an ecoat pack", ()) \
    X(string, atlas1, "", PACK_FILE, grid, pages[1], "Atlas page 1 of an ecoat pack", ()) \
    X(string, atlas2, "", PACK_FILE, grid, pages[2], "Atlas page 2 of an ecoat pack", ()) \
    X(string, atlas3, "", PACK_FILE, grid, pages[3], "Atlas page 3 of an ecoat pack", ()) \
    X(string, atlas4, "", PACK_FILE, grid, pages[4], "Atlas page 4 of an ecoat pack", ()) \
    X(string, atlas5, "", PACK_FILE, grid, pages[5], "Atlas page 5 of an ecoat pack", ()) \
    X(string, atlas6, "", PACK_FILE, grid, pages[6], "Atlas page 6 of an ecoat pack", ()) \
    X(string, atlas7, "", PACK_FILE, grid, pages[7], "Atlas page 7 of an ecoat pack", ()) \
    X(string, atlas8, "", PACK_FILE, grid, pages[8], "Atlas page 8 of an ecoat pack", ()) \
    X(string, atlas9, "", PACK_FILE, grid, pages[9], "Atlas page 9 of an ecoat pack", ()) \
    X(string, atlas10, "", PACK_FILE, grid, pages[10], "Atlas page 10 of an ecoat pack", ()) \
    X(string, atlas11, "", PACK_FILE, grid, pages[11], "Atlas page 11 of an ecoat pack", ()) \
    X(string, atlas12, "", PACK_FILE, grid, pages[12], "Atlas page 12 of an ecoat pack", ()) \
    X(string, atlas13, "", PACK_FILE, grid, pages[13], "Atlas page 13 of an ecoat pack", ()) \
    X(string, atlas14, "", PACK_FILE, grid, pages[14], "Atlas page 14 of an ecoat pack", ()) \
    X(string, atlas15, "", PACK_FILE, grid, pages[15], "Atlas page 15 of an ecoat pack", ()) \
    X(int, slots_per_page, 1, PACK, grid, slots_per_page, "Tiles per atlas page", (, int min = 1)) \
    X(string, cells, "", PACK_FILE, none, none, "Packed cell table (ecoat_cells.exr of an ecoat pack)", ()) \
    X(string, corners, "", PACK_FILE, grid, corners, "Packed corner table (ecoat_corners.exr of an ecoat pack)", ()) \
    X(int, tile_width, 64, PACK, grid, tile_width, "Tile width, pixels", (, int min = 1)) \
    X(int, tile_height, 64, PACK, grid, tile_height, "Tile height, pixels", (, int min = 1)) \
    X(int, atlas_columns, 1, PACK, grid, atlas_columns, "Tiles per atlas row", (, int min = 1)) \
    X(int, atlas_width, 64, PACK, grid, atlas_width, "Atlas width, pixels", (, int min = 1)) \
    X(int, atlas_height, 64, PACK, grid, atlas_height, "Atlas height, pixels", (, int min = 1)) \
    X(int, cells_width, 18, PACK, grid, cells_width, "Cell table width (theta_h samples)", (, int min = 1)) \
    X(int, cells_height, 6, PACK, grid, cells_height, "Cell table height", (, int min = 1)) \
    X(int, theta_h_kind, 1, PACK, grid, kind[0], "theta_h axis: 0 fixed, 1 square root, 2 uniform", ()) \
    X(int, theta_h_count, 18, PACK, grid, count[0], "Samples along theta_h", (, int min = 1)) \
    X(float, theta_h_step, 5.0, PACK, grid, step[0], "theta_h step, degrees", ()) \
    X(int, theta_d_kind, 2, PACK, grid, kind[1], "theta_d axis: 0 fixed, 2 uniform", ()) \
    X(int, theta_d_count, 6, PACK, grid, count[1], "Samples along theta_d", (, int min = 1)) \
    X(float, theta_d_step, 15.0, PACK, grid, step[1], "theta_d step, degrees", ()) \
    X(int, phi_d_kind, 0, PACK, grid, kind[2], "phi_d axis: 0 fixed, 2 uniform over [0, 90]", ()) \
    X(int, phi_d_count, 1, PACK, grid, count[2], "Samples along the folded phi_d", (, int min = 1)) \
    X(float, phi_d_step, 5.0, PACK, grid, step[2], "phi_d step, degrees", ()) \
    X(float, phi_d_fixed, 90.0, PACK, grid, phi_d_fixed, "phi_d of grids that fix it, degrees", ()) \
    X(float, refraction_ior, 0.0, PACK, grid, refraction_ior, "> 1: the dataset's grid lies inside a clear coat of this index", ()) \
    X(int, phi_h_kind, 0, PACK, grid, kind[3], "phi_h axis: 0 fixed, 3 periodic over [0, 360)", ()) \
    X(int, phi_h_count, 1, PACK, grid, count[3], "Samples along phi_h", (, int min = 1)) \
    X(float, phi_h_step, 15.0, PACK, grid, step[3], "phi_h step, degrees", ()) \
    X(int, btf, 0, PACK, grid, btf, "1: the data is a BTF (81 x 81 ring directions)", (, int min = 0, int max = 1)) \
    X(int, specular, 0, PACK, grid, specular, "BTF: 1 adds the specular fix's lobe", (, int min = 0, int max = 1)) \
    X(float, specular_k, 0.0, PACK, grid, specular_k, "BTF lobe: attenuation k", ()) \
    X(color, specular_color, color(1), PACK, grid, specular_color, "BTF lobe: specular colour c_s", ()) \
    X(float, specular_alpha, 100.0, PACK, grid, specular_alpha, "BTF lobe: shininess alpha", ()) \
    X(point, uv, point(0, 0, 0), LINKED, none, none, "Surface UV (from a Texture Coordinate node)", ()) \
    X(vector, tangent, vector(0, 0, 0), LINKED, none, none, "Surface tangent along the UV map's U (from a Tangent node); phi_h is measured from it", ()) \
    X(float, exposure, 0.0, ARTIST, none, none, "Artistic: exposure in stops (0: the data as measured)", ()) \
    X(color, tint, color(1), ARTIST, none, none, "Artistic: multiplies the coating's colour (white: off)", ()) \
    X(float, flake_scale, 1.0, ARTIST, none, none, "Artistic: scales the flakes (tile size) on the surface (1: as measured)", (, float min = 0.01)) \
    X(int, mapping, 0, ARTIST, none, none, "0: the UV map; 1: object-space triplanar (meshes without good UVs)", (, int min = 0, int max = 1)) \
    X(point, object_position, point(0, 0, 0), LINKED, none, none, "Object-space position (Texture Coordinate: Object), for triplanar mapping", ()) \
    X(normal, object_normal, normal(0, 0, 1), LINKED, none, none, "Object-space normal (Texture Coordinate: Normal), for triplanar mapping", ()) \
    X(float, tile_mm, 5.0, ARTIST, none, none, "Triplanar: the tile's physical size, millimetres (object scale included)", (, float min = 0.001)) \
    X(int, randomize, 0, ARTIST, none, none, "1: each tile cell turned and shifted at random, blended at the borders (hides repetition)", (, int min = 0, int max = 1)) \
    X(float, blend_width, 0.1, ARTIST, none, none, "Randomize: blend band at cell borders, in tiles", (, float min = 0.001, float max = 0.5)) \
    X(float, random_seed, 0.0, ARTIST, none, none, "Randomize: seed of the cells' turns and shifts", ()) \
    X(float, tiles_per_uv, 1.0, ARTIST, none, none, "How many tiles span one unit of the UV map", (, float min = 0)) \
    X(int, light_strata, 1, SCENE, none, none, "Samples per side for lights with extent (n x n, jittered anew each camera sample)", (, int min = 1, int max = 16)) \
    X(color, diffuse_albedo, color(0.5), PACK, fit, diffuse, "Fitted closures: albedo of the Diffuse BSDF", ()) \
    X(color, glossy_color, color(0), PACK, fit, glossy, "Fitted closures: colour of the Glossy BSDF (GGX, no Fresnel)", ()) \
    X(float, glossy_roughness, 0.5, PACK, none, none, "Fitted closures: roughness of the Glossy BSDF", (, float min = 0, float max = 1)) \
    X(float, coat_weight, 0.0, PACK, fit, coat_weight, "Fitted closures: weight of the clear coat's reflection", (, float min = 0)) \
    X(float, coat_ior, 1.5, PACK, fit, coat_ior, "Fitted closures: clear coat index of refraction", (, float min = 1)) \
    X(float, coat_roughness, 0.05, PACK, none, none, "Fitted closures: clear coat roughness", (, float min = 0, float max = 1)) \
    X(string, means, "", PACK_FILE, grid, means, "Each slot's mean (ecoat_means.exr of an ecoat pack): a distant tile's value", ()) \
    X(int, means_width, 1, PACK, grid, means_width, "Slots per row of the means texture", (, int min = 1)) \
    X(int, means_height, 1, PACK, grid, means_height, "Rows of the means texture", (, int min = 1)) \
    X(int, atlas_gutter_x, 1, PACK, grid, gutter_x, "Texels of wrapped edges left and right of each tile", (, int min = 1)) \
    X(int, atlas_gutter_y, 1, PACK, grid, gutter_y, "Texels of wrapped edges above and below each tile", (, int min = 1)) \
    X(int, atlas_mip, 0, PACK, grid, mip, "1: the atlas is MIP-filtered over the pixel's footprint (gutters of half a tile)", (, int min = 0, int max = 1)) \
    X(int, filter_lookups, 1, ARTIST, none, none, "1: lookups follow the pixel's footprint (a distant tile blends into its mean); 0: point lookups", (, int min = 0, int max = 1)) \
    X(int, stochastic_lookups, 1, ARTIST, none, none, "1: a lookup reads one of the images it interpolates, picked with the probability of its weight (a pixel's samples average to the interpolation): for lamps where the footprint spans a quarter tile, for the world's entries everywhere; 0: all of them", (, int min = 0, int max = 1)) \
    X(int, magnification, 0, ARTIST, none, none, "Close up: 0 bilinear, 1 smooth (bicubic) between texels", (, int min = 0, int max = 1)) \
    X(string, pattern, "", PACK_FILE, none, none, "The tile's texel pattern (ecoat_pattern.exr of an ecoat pack): the fitted Diffuse's colour per texel", ()) \
    X(string, world_table, "", SCENE, none, none, "The world's light table (ecoat world); empty: the world reaches the fitted closures only", ()) \
    X(int, world_samples, 2, SCENE, none, none, "World directions per shading point for what the closures miss (drawn anew each camera sample)", (, int min = 1, int max = 64)) \
    X(string, world_map, "", SCENE, none, none, "The world's map (ecoat world --map): radiance and the table's pdf per direction; with it one more direction a shading point is drawn from the fitted lobes", ()) \
    X(vector, world_rotation, vector(0, 0, 0), SCENE, none, none, "The world's Mapping rotation, Euler XYZ in radians: the map is read at R d for world direction d", ())

#define ECOAT_LIGHT_INPUTS(X, i) \
    X(i, int, type, 0, "0 off, 1 point, 2 sun, 3 spot, 4 area", ()) \
    X(i, point, position, point(0, 0, 0), "world position", ()) \
    X(i, vector, rotation, vector(0, 0, 0), "world rotation, Euler XYZ in radians", ()) \
    X(i, vector, scale, vector(1, 1, 1), "world scale", ()) \
    X(i, color, color, color(1, 1, 1), "colour", ()) \
    X(i, float, power, 0.0, "power in W (sun: strength in W/m^2)", (, float min = 0)) \
    X(i, float, size, 0.0, "radius (point, spot), angle (sun), size (area)", ()) \
    X(i, float, size_y, 0.0, "area height", ()) \
    X(i, int, sphere, 0, "1 for a sphere light (soft falloff off)", ()) \
    X(i, int, shape, 0, "area shape, 0 square, 1 rectangle, 2 disk, 3 ellipse", ()) \
    X(i, float, spot_size, 0.785398, "spot cone angle", ()) \
    X(i, float, spot_blend, 0.15, "spot blend", ())

#endif
