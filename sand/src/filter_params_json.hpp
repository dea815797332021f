#pragma once
// Internal: FilterParams <-> JSON, one list of keys for the results JSON's "params" block and the
// "filter" block of a configuration (sand/estimate_config.hpp).
#include <string>

#include <nlohmann/json.hpp>

#include "sand/filter.hpp"

namespace sand::detail {

nlohmann::json filter_params_to_json(const FilterParams& p);
// The keys `j` gives replace those fields of p; an unknown key or a value of the wrong type
// throws sand::Error naming `where` and the key.
void filter_params_from_json(const nlohmann::json& j, const std::string& where, FilterParams& p);

}  // namespace sand::detail
