#include "ecoat/synth.h"

#include "ecoat/log.h"
#include "ecoat/lookup.h"

namespace ecoat {

Result<Dataset> synthesize_dataset(const SynthOptions& o)
{
    using R = Result<Dataset>;
    ModelParameters params = o.parameters;
    if (o.pixel_pitch_mm) {
        if (params.count("tile_mm"))
            return R::invalid("a pixel pitch and the parameter tile_mm both set the tile's size; give one");
        if (!(*o.pixel_pitch_mm > 0.0)) return R::invalid("the pixel pitch must be positive");
        params["tile_mm"] = std::to_string(o.tile_size * *o.pixel_pitch_mm);
    }
    auto model = make_coating_model(o.preset, o.seed, params);
    if (!model)
        return R::invalid("preset " + o.preset + ": " + model.error() +
                          (o.pixel_pitch_mm ? " (the pixel pitch sets the parameter tile_mm)" : ""));
    DatasetHeader h;
    h.plan = o.plan;
    h.tile_width = h.tile_height = o.tile_size;
    h.tile_size_mm = (*model)->tile_size_mm();
    h.source = std::string(kSynthPrefix) + o.preset + " seed=" + std::to_string(o.seed);
    auto d = make_empty_dataset(h);
    if (!d) return R::invalid(d.error());
    if (Status st = fill_from_model(*d, **model, o.threads); !st) return R::failure(st.error());
    if (o.plan.representation == Representation::btf) {
        // The specular fix's lobe, fitted against the model itself.
        d->header.specular = fit_btf_specular(*d, model->get());
        log_info("specular lobe fitted: k " + std::to_string(d->header.specular.k) + ", alpha " +
                 std::to_string(d->header.specular.alpha));
    }
    return d;
}

}  // namespace ecoat
