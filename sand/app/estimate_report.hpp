#pragma once
// What `sand estimate` prints and writes for a frame: the tables, the overlay.
#include <string>

#include "sand/estimator.hpp"
#include "sand/pipeline.hpp"

namespace sand::app {

// A progress line on stderr: rewritten in place on a terminal, every 25 iterations in a log.
ProgressFn progress_line(bool quiet);

// "stage 1: N pyramid levels, ..." with each class's best confidence.
void print_stage1(const Stage1& s, double min_peak);
// The per-object table (presence, weights, iterations, ADD / ADD-S and whether under 0.1 x diameter).
void print_table(const FrameResult& f, const ModelLibrary& models);
// Its error columns, "-" where unknown: the error (mm), "yes"/"no" for under 0.1 x diameter, ADD-S (mm).
struct ErrorCells {
  std::string error, within, adds;
};
ErrorCells error_cells(const ObjectResult& r, const ModelLibrary& models);
// --score-gt's table (GtScore).
void print_gt_scores(const std::vector<GtScore>& rows);
// "stage 2: ... s for N object(s) x P particles ...".
void print_stage2(const FrameEstimate& e, uint32_t particles);

// The models' outlines and refined boxes on the colour image (or on the coloured depth).
void write_overlay(const std::string& file, const Frame& frame, const FrameEstimate& e, ModelLibrary& models);

}  // namespace sand::app
