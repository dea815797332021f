#include "estimate_report.hpp"

#include <cstdio>

#include <unistd.h>

#include "common.hpp"
#include "overlay.hpp"

namespace sand::app {

ProgressFn progress_line(bool quiet) {
  if (quiet) return {};
  const bool tty = isatty(fileno(stderr)) != 0;
  return [tty](const Progress& p) {
    const bool last = p.iteration == p.max_iterations || p.active_objects == 0;
    if (!tty && p.iteration % 25 != 0 && !last) return;
    std::fprintf(stderr, "%s  iteration %4u/%u  active objects %u  best mean weight %.3f   %s", tty ? "\r" : "",
                 p.iteration, p.max_iterations, p.active_objects, p.best_mean_weight, tty ? "" : "\n");
    std::fflush(stderr);
  };
}

void print_stage1(const Stage1& s, double min_peak) {
  std::printf("stage 1: %zu pyramid levels, %.2f s; %zu of %zu classes", s.levels, s.seconds, s.boxes.size(),
              s.classes.size());
  if (s.thresholded) std::printf(" reach --min-peak %.2f", min_peak);
  std::printf(":");
  for (const auto& [id, list] : s.boxes) std::printf(" %d (c %.2f)", id, list.empty() ? 0.0 : list.front().c);
  std::printf("\n");
  std::fflush(stdout);
}

ErrorCells error_cells(const ObjectResult& r, const ModelLibrary& models) {
  char err[32] = "-", ok[8] = "-", adds[32] = "-";
  if (r.adds_m) std::snprintf(adds, sizeof adds, "%.1f", *r.adds_m * 1000);
  if (r.error_m) {
    std::snprintf(err, sizeof err, "%.1f", *r.error_m * 1000);
    const ModelInfo* info = models.info(r.estimate.obj_id);
    const double d = info ? info->diameter : 0;
    if (d > 0) std::snprintf(ok, sizeof ok, "%s", *r.error_m < 0.1 * d ? "yes" : "no");
  }
  return {err, ok, adds};
}

void print_table(const FrameResult& f, const ModelLibrary& models) {
  std::printf("%-7s %-22s %-7s %7s %7s %6s %5s %-6s %9s %6s %9s  %s\n", "obj_id", "name", "present", "best", "mean",
              "iters", "conv", "metric", "error(mm)", "<0.1d", "ADD-S(mm)", "reason");
  for (const ObjectResult& r : f.objects) {
    const ObjectEstimate& e = r.estimate;
    const ErrorCells c = error_cells(r, models);
    std::printf("%-7d %-22s %-7s %7.3f %7.3f %6u %5s %-6s %9s %6s %9s  %s\n", e.obj_id, r.name.c_str(),
                e.present ? "yes" : "no", e.best_weight, e.mean_weight, e.iterations, e.converged ? "yes" : "no",
                r.error_m ? r.metric.c_str() : "-", c.error.c_str(), c.within.c_str(), c.adds.c_str(), e.reason.c_str());
  }
}

void print_gt_scores(const std::vector<GtScore>& rows) {
  std::printf("%-7s %9s %9s %12s %9s %6s %6s   %-24s %-24s\n", "obj_id", "W(est)", "W(gt)", "W(gt) best", "box", "c",
              "boxes", "estimate: N_b N_r Nib Nin", "gt, best box: same");
  for (const GtScore& r : rows) {
    if (!r.scored) {
      std::printf("%-7d %9s   (no ground truth, or it did not run)\n", r.obj_id, "-");
      continue;
    }
    char es[64], gs[64];
    std::snprintf(es, sizeof es, "%u %u %u %u", r.est_counts[0], r.est_counts[1], r.est_counts[2], r.est_counts[3]);
    std::snprintf(gs, sizeof gs, "%u %u %u %u", r.gt_counts[0], r.gt_counts[1], r.gt_counts[2], r.gt_counts[3]);
    std::printf("%-7d %9.3f %9.3f %12.3f %9u %6.3f %6u   %-24s %-24s\n", r.obj_id, r.w_est, r.w_gt, r.w_gt_best,
                r.best_box, r.best_c, r.boxes, es, gs);
  }
  std::printf("(W(gt): the ground-truth pose with the estimate's box; W(gt) best: with the best of the object's "
              "first `boxes` boxes, index `box`, confidence c)\n");
}

void print_stage2(const FrameEstimate& e, uint32_t particles) {
  std::printf("stage 2: %.3f s for %zu object(s) x %u particles (setup %.3f s: LOD and pipelines)%s%s\n", e.stage2_s,
              e.queries, particles, e.setup_s, e.device.empty() ? "" : ", device ", e.device.c_str());
  if (e.seeds_s > 0) std::printf("seeds (FPFH): %zu pose(s) among the proposals, %.3f s of stage 2\n", e.seeds, e.seeds_s);
  if (e.support.found)
    std::printf("support plane: %.1f %% of the valid depth (%u pixels) explained by the scene, not by objects\n",
                100.0 * e.support.fraction, e.support.pixels);
  if (e.polish_s > 0) std::printf("polish (ICP): %zu estimate(s) replaced, %.3f s of stage 2\n", e.polished, e.polish_s);
}

void write_overlay(const std::string& file, const Frame& frame, const FrameEstimate& e, ModelLibrary& models) {
  std::vector<OverlayItem> items;
  for (const ObjectResult& r : e.result.objects) {
    OverlayItem item;
    item.estimate = r.estimate;
    if (const auto b = e.input_box.find(r.estimate.obj_id); b != e.input_box.end()) {
      item.mesh = &models.mesh(r.estimate.obj_id);
      item.input_box = b->second;
    }
    items.push_back(item);
  }
  cv::Mat base = frame.rgb;
  if (base.empty()) {
    const cv::Mat d(frame.K.height, frame.K.width, CV_32F, const_cast<float*>(frame.depth.depth.data()));
    base = colorize_depth(d, 0.3, 2.0);
  }
  write_image(file, draw_overlay(base, frame.K, items));
}

}  // namespace sand::app
