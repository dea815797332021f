// The host side of the search (SPEC 3b): proposals split into modes, the iteration loop with its
// stopping rules, explaining away, and the estimate. The GPU side is particle_filter.cpp.
#include <algorithm>
#include <cmath>
#include <limits>

#include "filter_impl.hpp"
#include "sand/engine/error.hpp"

namespace sand {

namespace {
// The refined box: the projected footprint of the estimate (pixels whose centre it covers).
Box footprint_box(const Mesh& mesh, const glm::mat4& T, const Intrinsics& K, const RasterOptions& opt, double c) {
  const DepthImage img = cpu_render_image(mesh, T, K, opt);
  int x0 = img.width, y0 = img.height, x1 = -1, y1 = -1;
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x)
      if (img.at(x, y) > 0) { x0 = std::min(x0, x); y0 = std::min(y0, y); x1 = std::max(x1, x); y1 = std::max(y1, y); }
  if (x1 < 0) return Box{0, 0, 0, 0, c};
  return Box{static_cast<double>(x0), static_cast<double>(y0), static_cast<double>(x1 + 1), static_cast<double>(y1 + 1), c};
}
}  // namespace

double rotation_angle(const glm::vec4& a, const glm::vec4& b) {
  const double d = std::abs(static_cast<double>(a.x) * b.x + static_cast<double>(a.y) * b.y + static_cast<double>(a.z) * b.z +
                            static_cast<double>(a.w) * b.w);
  return 2.0 * std::acos(std::min(1.0, d));
}

std::vector<uint32_t> top_boxes(std::span<const Box> boxes, uint32_t k) {
  std::vector<uint32_t> idx(boxes.size());
  for (uint32_t j = 0; j < idx.size(); ++j) idx[j] = j;
  if (k == 0 || k >= idx.size()) return idx;
  std::stable_sort(idx.begin(), idx.end(), [&](uint32_t a, uint32_t b) { return boxes[a].c > boxes[b].c; });
  idx.resize(k);
  std::sort(idx.begin(), idx.end());  // list order kept
  return idx;
}

std::vector<std::vector<uint32_t>> split_modes(std::span<const gpu::Particle> candidates, std::span<const uint32_t> order,
                                               uint32_t modes, uint32_t per_mode, double separation_rad) {
  std::vector<uint32_t> seeds;
  for (const uint32_t c : order) {
    if (seeds.size() == modes) break;
    const bool apart = std::all_of(seeds.begin(), seeds.end(), [&](uint32_t s) {
      return rotation_angle(candidates[c].rotation, candidates[s].rotation) >= separation_rad;
    });
    if (apart) seeds.push_back(c);
  }
  std::vector<std::vector<uint32_t>> members(modes);
  size_t full = 0;
  for (const uint32_t c : order) {
    if (full == seeds.size()) break;
    size_t nearest = 0;
    double least = std::numeric_limits<double>::infinity();
    for (size_t j = 0; j < seeds.size(); ++j) {
      const double a = rotation_angle(candidates[c].rotation, candidates[seeds[j]].rotation);
      if (a < least) { least = a; nearest = j; }
    }
    if (members[nearest].size() < per_mode && (members[nearest].push_back(c), members[nearest].size() == per_mode)) ++full;
  }
  return members;
}

// The filter's objects are the queries' slots: query q runs as slots q M .. q M + M - 1 (M =
// FilterParams::modes), each of params.particles particles (estimate() sets it per slot).
void ParticleFilter::propose(const Observation& obs, std::span<const ObjectQuery> queries, std::span<const uint32_t> first_box,
                             bool from_pool) {
  Impl& m = *impl_;
  const uint32_t n_q = static_cast<uint32_t>(queries.size());
  const uint32_t M = static_cast<uint32_t>(m.objects.size()) / n_q;
  const uint32_t n = m.params.particles;  // per slot
  const uint32_t G = M * n;               // per query: how many candidates one render scores
  if (m.proposal_pool.size() != n_q) m.proposal_pool.assign(n_q, {});
  std::vector<uint32_t> was_active(m.objects.size());
  for (size_t s = 0; s < m.objects.size(); ++s) was_active[s] = m.objects[s].range.z;
  // A query takes part when one of its slots is active; then every slot of it that can run does.
  std::vector<uint8_t> takes_part(n_q, 0);
  for (size_t s = 0; s < m.objects.size(); ++s)
    if (was_active[s]) takes_part[s / M] = 1;
  const auto runnable = [&](uint32_t s) { return m.absent_reason[s].empty(); };
  // Candidates per query; meta.x is a box index in the query's own list until placed in a slot.
  std::vector<std::vector<gpu::Particle>> cand(n_q);
  std::vector<gpu::Particle> start = particles();  // one read of the generation
  size_t most = 0;
  for (uint32_t q = 0; q < n_q; ++q) {
    if (!takes_part[q]) continue;
    if (from_pool && !m.proposal_pool[q].empty()) {
      // The pool and the query's current generations, re-scored together: a refined pose that
      // the claims leave intact keeps its place.
      cand[q] = m.proposal_pool[q];
      for (uint32_t s = q * M; s < (q + 1) * M; ++s) {
        if (!was_active[s]) continue;
        for (uint32_t i = 0; i < n; ++i) {
          gpu::Particle p = start[m.objects[s].range.x + i];
          p.meta.x -= first_box[s];
          cand[q].push_back(p);
        }
      }
    } else {
      const std::vector<uint32_t> proposal_box = top_boxes(queries[q].boxes, m.params.proposal_boxes);
      const uint32_t places =
          std::max<uint32_t>(static_cast<uint32_t>(proposal_box.size()), 1) * std::max<uint32_t>(m.params.proposal_depths, 1);
      // A seed pose is scored in each of the proposal boxes as well as its own: the box it was
      // registered in (a low-confidence box, or one wider than the object) is not always the box
      // that pose explains best, and a particle keeps its box.
      std::vector<gpu::Particle> seeded;
      for (const SeedPose& seed : queries[q].seeds) {
        if (seed.box >= queries[q].boxes.size())
          throw Error("object " + std::to_string(queries[q].obj_id) + ": a seed pose names box " + std::to_string(seed.box) +
                      " of " + std::to_string(queries[q].boxes.size()));
        seeded.push_back(make_particle(seed.T_cam_obj, seed.box, q * M));
        for (const uint32_t b : proposal_box)
          if (b != seed.box) seeded.push_back(make_particle(seed.T_cam_obj, b, q * M));
      }
      // The seeds take the place of grid candidates, so that the proposals' renders stay as many.
      const uint32_t n_seeds = static_cast<uint32_t>(seeded.size());
      const uint32_t grid_n = m.params.proposals > n_seeds ? (m.params.proposals - n_seeds) / places : 0;
      const std::vector<glm::vec4> grid = so3_grid(std::max<uint32_t>(1, grid_n));
      cand[q] = proposal_candidates(obs, queries[q], m.lods[queries[q].mesh], q * M, 0, grid, m.params);
      cand[q].insert(cand[q].end(), seeded.begin(), seeded.end());
      // Nothing stands under the support (FilterParams::explain_support): candidates whose bounding
      // sphere lies below the table's plane are not scored, and a query left with none is absent.
      if (m.support.found) {
        const gpu::ObjectData& o = m.objects[q * M];
        const auto below = [&](const gpu::Particle& p) {
          const glm::vec4 c = particle_pose(p) * glm::vec4(glm::vec3(o.sphere), 1.0f);
          return below_support(m.support, glm::dvec3(glm::vec3(c)), o.sphere.w);
        };
        const bool had = !cand[q].empty();
        std::erase_if(cand[q], below);
        if (had && cand[q].empty()) {
          for (uint32_t s = q * M; s < (q + 1) * M; ++s) {
            m.absent_reason[s] = "every place its boxes give lies below the support plane (the table)";
            was_active[s] = 0;
            m.objects[s].range.z = 0;
          }
          takes_part[q] = 0;
          continue;
        }
      }
    }
    most = std::max(most, cand[q].size());
  }
  if (most == 0) {
    m.object_buf.write(m.objects.data(), m.objects.size() * sizeof(gpu::ObjectData));
    return;
  }
  const auto place = [&](gpu::Particle p, uint32_t s, uint32_t i, std::vector<gpu::Particle>& into) {
    p.meta.x += first_box[s];
    p.meta.y = s;
    p.meta.z = m.objects[s].range.x + i;
    into[m.objects[s].range.x + i] = p;
  };
  std::vector<std::vector<std::pair<float, uint32_t>>> scored(n_q);  // (weight, candidate) per query
  for (size_t batch = 0; batch * G < most; ++batch) {
    std::vector<gpu::Particle> slots = start;
    const size_t lo = batch * G;
    for (uint32_t q = 0; q < n_q; ++q) {
      const bool any = takes_part[q] && lo < cand[q].size();
      for (uint32_t s = q * M; s < (q + 1) * M; ++s) m.objects[s].range.z = any && runnable(s) ? 1u : 0u;
      if (!any) continue;
      for (uint32_t i = 0; i < G; ++i)  // a short last batch repeats its last candidate
        place(cand[q][std::min(lo + i, cand[q].size() - 1)], q * M + i / n, i % n, slots);
    }
    m.object_buf.write(m.objects.data(), m.objects.size() * sizeof(gpu::ObjectData));
    set_particles(slots);
    score();
    const auto* sc = static_cast<const gpu::TileScore*>(m.scores.mapped());
    for (uint32_t q = 0; q < n_q; ++q) {
      if (!takes_part[q] || lo >= cand[q].size()) continue;
      for (uint32_t i = 0; i < G && lo + i < cand[q].size(); ++i)
        scored[q].emplace_back(sc[m.objects[q * M + i / n].range.x + i % n].weight.x, static_cast<uint32_t>(lo + i));
    }
  }
  const double separation = m.params.mode_separation_deg * M_PI / 180.0;
  for (uint32_t q = 0; q < n_q; ++q) {
    for (uint32_t s = q * M; s < (q + 1) * M; ++s) m.objects[s].range.z = was_active[s];
    if (scored[q].empty()) continue;
    // Ties: the earlier candidate.
    std::stable_sort(scored[q].begin(), scored[q].end(), [](const auto& a, const auto& b) { return a.first > b.first; });
    std::vector<uint32_t> order(scored[q].size());
    for (size_t i = 0; i < order.size(); ++i) order[i] = scored[q][i].second;
    // The pool a later re-proposal (explaining away) re-scores: the best eighth, at least G.
    if (!from_pool) {
      const size_t keep = std::min(order.size(), std::max<size_t>(G, cand[q].size() / 8));
      m.proposal_pool[q].clear();
      for (size_t i = 0; i < keep; ++i) m.proposal_pool[q].push_back(cand[q][order[i]]);
    }
    // Each mode starts from its best members (with fewer members than particles, all of them
    // repeated in order of weight); a mode without a seed does not run.
    const std::vector<std::vector<uint32_t>> members = split_modes(cand[q], order, M, n, separation);
    for (uint32_t j = 0; j < M; ++j) {
      const uint32_t s = q * M + j;
      m.objects[s].range.z = runnable(s) && !members[j].empty() ? 1u : 0u;
      if (!m.objects[s].range.z) continue;
      for (uint32_t i = 0; i < n; ++i) place(cand[q][members[j][i % members[j].size()]], s, i, start);
    }
  }
  m.object_buf.write(m.objects.data(), m.objects.size() * sizeof(gpu::ObjectData));
  set_particles(start);
}

std::vector<ObjectEstimate> ParticleFilter::estimate(const Observation& obs, std::span<const ObjectQuery> queries,
                                                     const ProgressFn& progress) {
  Impl& m = *impl_;
  const uint32_t n_q = static_cast<uint32_t>(queries.size());
  const uint32_t M = m.params.modes;
  // Query q runs as slots q M .. q M + M - 1 of particles / M particles each.
  std::vector<ObjectQuery> slot_queries;
  for (const ObjectQuery& q : queries) slot_queries.insert(slot_queries.end(), M, q);
  struct Restore {
    uint32_t& n;
    uint32_t v;
    ~Restore() { n = v; }
  } restore{m.params.particles, m.params.particles};
  m.params.particles = std::max<uint32_t>(1, m.params.particles / M);
  load(obs, slot_queries);
  const uint32_t n_s = n_q * M;
  const FilterParams& P = m.params;
  std::vector<double> best(n_s, -1.0), mean(n_s, 0.0);
  std::vector<glm::mat4> pose(n_s, glm::mat4(1.0f));
  std::vector<uint32_t> box_index(n_s, 0), iterations(n_s, 0);
  std::vector<uint8_t> converged(n_s, 0), done(n_q, 0);
  std::vector<uint32_t> first_box(n_s, 0);  // boxes are flattened slot by slot
  for (uint32_t b = static_cast<uint32_t>(m.boxes.size()); b-- > 0;) first_box[static_cast<uint32_t>(m.boxes[b].info.y)] = b;
  std::vector<ObjectEstimate> out(n_q);
  for (uint32_t q = 0; q < n_q; ++q) {
    out[q].obj_id = queries[q].obj_id;
    if (!m.objects[q * M].range.z) {
      out[q].reason = m.absent_reason[q * M];
      done[q] = 1;
    }
  }
  if (P.proposals > 0) {
    propose(obs, queries, first_box);
    for (uint32_t q = 0; q < n_q; ++q)  // the proposals may find a query nowhere to stand
      if (!done[q] && !m.absent_reason[q * M].empty()) {
        out[q].reason = m.absent_reason[q * M];
        done[q] = 1;
      }
  }
  std::vector<double> best_at_stall(n_s, -1.0);  // best weight when the stall window began
  bool restart_from_proposals = false;           // the generation is a fresh proposal: score it, do not resample
  std::vector<uint32_t> stall_start(n_s, 0);
  std::vector<uint32_t> started(n_q, 0);  // iteration of the query's (re)start
  std::vector<uint8_t> turned(n_q, 0);    // its turned modes have started (FilterParams::symmetry_turns)
  // Turned modes of query q whose best population is b: the other populations (M > 1) start from
  // b's pose turned by the model's near-symmetries. False when the model has none.
  const auto start_turns = [&](uint32_t q, uint32_t b, uint32_t k) {
    const std::vector<glm::mat4>& turns = m.turns[queries[q].mesh]->get(m.lods[queries[q].mesh], P.symmetry_turns);
    if (turns.empty()) return false;
    std::vector<uint32_t> slots;
    for (uint32_t s = q * M; s < (q + 1) * M; ++s)
      if (s != b) slots.push_back(s);
    std::vector<gpu::Particle> ps = particles();
    for (size_t j = 0; j < slots.size(); ++j) {
      std::vector<glm::mat4> mine;
      for (size_t i = j; i < turns.size(); i += slots.size()) mine.push_back(turns[i]);
      if (mine.empty()) continue;
      const uint32_t s = slots[j];
      const gpu::ObjectData& o = m.objects[s];
      for (uint32_t i = 0; i < o.range.y; ++i)
        ps[o.range.x + i] = make_particle(pose[b] * mine[i % mine.size()], first_box[s] + box_index[b], s);
      m.objects[s].range.z = 1;
      best[s] = -1.0;
      best_at_stall[s] = -1.0;
      stall_start[s] = k + 1;
    }
    set_particles(ps);
    started[q] = k + 1;
    return true;
  };
  // The query's best population (its turned modes included, once they run).
  const auto best_slot = [&](uint32_t q) {
    uint32_t b = q * M;
    for (uint32_t s = q * M + 1; s < (q + 1) * M; ++s)
      if (best[s] > best[b]) b = s;
    return b;
  };
  for (uint32_t k = 0; k < P.max_iterations; ++k) {
    // Generation k is generation k-1 resampled with the noise of iteration k-1, then scored.
    if (k == 0 || restart_from_proposals) score(); else step(k - 1);
    restart_from_proposals = false;
    const auto* red = static_cast<const gpu::ObjectReduction*>(m.reductions.mapped());
    const auto* parts = static_cast<const gpu::Particle*>(m.particles[m.current].mapped());
    for (uint32_t s = 0; s < n_s; ++s) {
      if (!m.objects[s].range.z) continue;
      const uint32_t q = s / M;
      iterations[s] = k + 1;
      mean[s] = red[s].stats.z;
      if (red[s].stats.y > best[s]) {  // best particle seen so far, any generation
        best[s] = red[s].stats.y;
        pose[s] = particle_pose(parts[red[s].best.x]);
        box_index[s] = parts[red[s].best.x].meta.x - first_box[s];
      }
      // The stall window restarts whenever the best weight rises by more than the tolerance.
      if (best[s] > best_at_stall[s] + P.stall_tolerance) {
        best_at_stall[s] = best[s];
        stall_start[s] = k;
      }
      // Turned modes start from a stopped pose's turns: they settle sooner.
      const uint32_t window = turned[q] ? P.turn_stall_iterations : P.stall_iterations;
      const bool stalled = window > 0 && k - stall_start[s] >= window;
      // Counted from the query's (re)start: a claim restarts the others' search (explaining away).
      const bool hopeless = P.give_up_iterations > 0 && k + 1 >= started[q] + P.give_up_iterations &&
                            best[s] < P.give_up_fraction * P.presence_threshold;
      if (k + 1 >= P.min_iterations && (mean[s] > P.tau || stalled || hopeless)) {
        converged[s] = !hopeless;
        m.objects[s].range.z = 0;  // frozen: no more render time
      }
    }
    // A mode that has fallen behind its query's best stops.
    if (M > 1)
      for (uint32_t q = 0; q < n_q; ++q) {
        if (done[q] || k + 1 < started[q] + P.mode_prune_iterations) continue;
        const double lead = best[best_slot(q)];
        for (uint32_t s = q * M; s < (q + 1) * M; ++s)
          if (m.objects[s].range.z && best[s] < lead - P.mode_margin) m.objects[s].range.z = 0;
      }
    // A query is done when all its modes have stopped; a present one explains its pixels away.
    bool claimed = false;
    uint32_t active = 0;
    double best_mean = 0;
    for (uint32_t q = 0; q < n_q; ++q) {
      if (done[q]) continue;
      bool running = false;
      for (uint32_t s = q * M; s < (q + 1) * M; ++s)
        if (m.objects[s].range.z) {
          running = true;
          best_mean = std::max(best_mean, mean[s]);
        }
      if (running) {
        ++active;
        continue;
      }
      const uint32_t b = best_slot(q);
      const bool can_claim = P.explain_away && best[b] >= P.presence_threshold && best[b] >= P.claim_threshold;
      // A turned mode that won claims what its pose explains beyond the first claim, without
      // restarting the others: the pose moved within the query's own footprint.
      if (can_claim && claim(b, pose[b]) > 0 && !turned[q]) claimed = true;
      // Its turned modes, once: they see the query's claim as their own.
      if (P.symmetry_turns > 0 && M > 1 && !turned[q] && best[b] >= P.presence_threshold) {
        turned[q] = 1;
        if (start_turns(q, b, k)) {
          restart_from_proposals = true;  // the turned generation is scored before it is resampled
          ++active;
          continue;
        }
      }
      done[q] = 1;
    }
    if (claimed && active > 0) {
      // What the others saw of the claimed pixels is explained: their search starts again on the rest.
      for (uint32_t q = 0; q < n_q; ++q) {
        if (done[q] || turned[q]) continue;  // turned modes run on, as a stopped query's pose stays
        started[q] = k + 1;
        for (uint32_t s = q * M; s < (q + 1) * M; ++s) {
          best[s] = -1.0;
          best_at_stall[s] = -1.0;
          stall_start[s] = k + 1;
        }
      }
      if (P.proposals > 0) {
        // Turned modes are not proposed again: held out of the proposal, then running on.
        std::vector<uint32_t> held;
        for (uint32_t q = 0; q < n_q; ++q) {
          if (!turned[q] || done[q]) continue;
          for (uint32_t s = q * M; s < (q + 1) * M; ++s)
            if (m.objects[s].range.z) {
              held.push_back(s);
              m.objects[s].range.z = 0;
            }
        }
        propose(obs, queries, first_box, true);  // writes the objects' buffer before it scores
        for (const uint32_t s : held) m.objects[s].range.z = 1;
        restart_from_proposals = true;
      }
    }
    m.object_buf.write(m.objects.data(), m.objects.size() * sizeof(gpu::ObjectData));
    if (progress) progress(Progress{k + 1, P.max_iterations, active, best_mean});
    if (active == 0) break;
  }
  // Explaining away to the end, decided by weight rather than by the order in which queries
  // stopped: during the search the first query to stop claims what it explains, so a wrong model
  // that settled early on another object's surface (an untextured box on the real foam brick) takes
  // its pixels, and the right model, found later on what is left, loses to it. So every present
  // query's modes are scored again at their best poses with no object's claims, the queries claim
  // in order of that weight (the best explanation of a pixel keeps it), and all are scored once
  // more on those claims: the query's estimate is its best mode there, and an estimate whose
  // pixels a better one explains no longer fits them.
  std::vector<double> before(n_q, -1.0);
  if (P.explain_away) {
    for (uint32_t q = 0; q < n_q; ++q)
      if (best[best_slot(q)] >= P.presence_threshold) before[q] = best[best_slot(q)];
    const std::vector<gpu::Particle> generation = particles();
    // Every mode of every query in `before` at its best pose, scored on the claims as they stand.
    const auto rescore = [&] {
      std::vector<gpu::Particle> ps = generation;
      bool any = false;
      for (uint32_t s = 0; s < n_s; ++s) m.objects[s].range.z = 0;
      for (uint32_t q = 0; q < n_q; ++q) {
        if (before[q] < 0) continue;
        for (uint32_t s = q * M; s < (q + 1) * M; ++s) {
          if (best[s] < 0) continue;  // a mode that never ran
          const gpu::ObjectData& o = m.objects[s];
          for (uint32_t i = 0; i < o.range.y; ++i) ps[o.range.x + i] = make_particle(pose[s], first_box[s] + box_index[s], s);
          m.objects[s].range.z = 1;
          any = true;
        }
      }
      if (!any) return;
      m.object_buf.write(m.objects.data(), m.objects.size() * sizeof(gpu::ObjectData));
      set_particles(ps);
      score();
      const auto* red = static_cast<const gpu::ObjectReduction*>(m.reductions.mapped());
      for (uint32_t s = 0; s < n_s; ++s) {
        if (!m.objects[s].range.z) continue;
        best[s] = red[s].stats.y;
        m.objects[s].range.z = 0;
      }
    };
    unclaim();
    rescore();
    std::vector<uint32_t> order;
    for (uint32_t q = 0; q < n_q; ++q)
      if (before[q] >= 0) order.push_back(q);
    std::stable_sort(order.begin(), order.end(),
                     [&](uint32_t x, uint32_t y) { return best[best_slot(x)] > best[best_slot(y)]; });
    for (const uint32_t q : order) {
      const uint32_t b = best_slot(q);
      if (best[b] >= P.presence_threshold && best[b] >= P.claim_threshold) claim(b, pose[b]);
    }
    rescore();
  }
  const RasterOptions ro{P.z_near, P.z_far};
  for (uint32_t q = 0; q < n_q; ++q) {
    ObjectEstimate& e = out[q];
    const uint32_t b = best_slot(q);
    if (best[b] < 0) continue;  // never ran: reason already set
    e.T_cam_obj = pose[b];
    e.best_weight = best[b];
    e.mean_weight = mean[b];
    e.converged = converged[b];
    e.box_index = box_index[b];
    for (uint32_t s = q * M; s < (q + 1) * M; ++s) e.iterations = std::max(e.iterations, iterations[s]);
    e.present = best[b] >= P.presence_threshold;
    if (!e.present) {
      e.reason = "best weight " + std::to_string(best[b]) + " is under the presence threshold " +
                 std::to_string(P.presence_threshold);
      if (before[q] >= 0)
        e.reason += " once the pixels other objects explain are theirs (" + std::to_string(before[q]) + " before)";
    }
    e.refined_box = footprint_box(m.lods[queries[q].mesh], e.T_cam_obj, m.K, ro, best[b]);
    if (e.box_index < queries[q].boxes.size()) e.box = queries[q].boxes[e.box_index];
  }
  return out;
}

}  // namespace sand
