#include <pfem/sparse_ldlt.h>
#include <pfem/short_vector_kernels.h>
#include <pfem/wide_kernels.h>
#include <pfem/worker_pool.h>

#include <Eigen/Dense>
#include <Eigen/OrderingMethods>
#include <Eigen/SparseCore>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <functional>
#include <numeric>
#include <stdexcept>
#include <type_traits>

namespace PFEM
{
  namespace
  {
    template <typename Number>
    using MatrixMap =
      Eigen::Map<Eigen::Matrix<Number, Eigen::Dynamic, Eigen::Dynamic>, 0, Eigen::OuterStride<>>;

    /// AMD order of the symmetric pattern: permuted k is original order[k].
    std::vector<int>
    amd_order(const int n, const int *row_start, const int *column)
    {
      std::vector<double> ones(row_start[n], 1.);
      const Eigen::Map<const Eigen::SparseMatrix<double, Eigen::RowMajor, int>> pattern(
        n, n, row_start[n], row_start, column, ones.data());
      // Symmetric, so the compressed rows are also compressed columns.
      const Eigen::SparseMatrix<double, Eigen::ColMajor, int> columns = pattern.transpose();
      Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> inverse;
      Eigen::AMDOrdering<int>()(columns, inverse);
      return std::vector<int>(inverse.indices().data(), inverse.indices().data() + n);
    }

    /// Elimination tree of the matrix permuted by `order` (parent or -1).
    std::vector<int>
    elimination_tree(const int n, const int *row_start, const int *column,
                     const std::vector<int> &order, const std::vector<int> &inverse)
    {
      std::vector<int> parent(n, -1), ancestor(n, -1);
      for (int k = 0; k < n; ++k)
        for (int e = row_start[order[k]]; e < row_start[order[k] + 1]; ++e)
          for (int i = inverse[column[e]]; i != -1 && i < k;)
            {
              const int next = ancestor[i];
              ancestor[i]    = k;
              if (next == -1)
                parent[i] = k;
              i = next;
            }
      return parent;
    }

    /// A postorder of the forest: postorder[k] is the k-th node visited.
    std::vector<int>
    postorder(const std::vector<int> &parent)
    {
      const int        n = parent.size();
      std::vector<int> first_child(n, -1), next_sibling(n, -1);
      for (int j = n - 1; j >= 0; --j)
        if (parent[j] != -1)
          {
            next_sibling[j]        = first_child[parent[j]];
            first_child[parent[j]] = j;
          }
      std::vector<int> order, stack;
      order.reserve(n);
      for (int root = 0; root < n; ++root)
        if (parent[root] == -1)
          {
            stack.push_back(root);
            while (!stack.empty())
              {
                const int j = stack.back();
                if (first_child[j] != -1)
                  {
                    stack.push_back(first_child[j]);
                    first_child[j] = -1; // visit each child list once
                  }
                else
                  {
                    stack.pop_back();
                    order.push_back(j);
                    if (!stack.empty() && next_sibling[j] != -1)
                      stack.push_back(next_sibling[j]);
                  }
              }
          }
      return order;
    }


    /// The unknowns in groups of consecutive rows with the same pattern
    /// (the unknowns of a node), and the graph of the groups. The symbolic
    /// analysis works on that graph: the unknowns of a group stay
    /// indistinguishable during the elimination.
    struct GroupGraph
    {
      std::vector<int> group_start; ///< first unknown of each group, and n
      std::vector<int> graph_start, graph; ///< neighbour groups, compressed

      int
      size() const
      {
        return group_start.size() - 1;
      }

      int
      width(const int g) const
      {
        return group_start[g + 1] - group_start[g];
      }
    };

    GroupGraph
    group_graph(const int n, const int *row_start, const int *column)
    {
      GroupGraph groups;
      groups.group_start.assign(1, 0);
      for (int i = 1; i < n; ++i)
        if (!std::equal(column + row_start[i - 1],
                        column + row_start[i],
                        column + row_start[i],
                        column + row_start[i + 1]))
          groups.group_start.push_back(i);
      const int n_groups = groups.group_start.size();
      groups.group_start.push_back(n);
      std::vector<int> group_of(n);
      for (int g = 0; g < n_groups; ++g)
        std::fill(group_of.begin() + groups.group_start[g],
                  group_of.begin() + groups.group_start[g + 1],
                  g);

      std::vector<int> &graph = groups.graph;
      groups.graph_start.assign(1, 0);
      for (int g = 0; g < n_groups; ++g)
        {
          const int r = groups.group_start[g];
          for (int e = row_start[r]; e < row_start[r + 1]; ++e)
            if (graph.size() == std::size_t(groups.graph_start.back()) ||
                graph.back() != group_of[column[e]])
              graph.push_back(group_of[column[e]]);
          groups.graph_start.push_back(graph.size());
        }
      return groups;
    }


    /// The elimination order of the groups (permuted k is group order[k])
    /// and its elimination tree (parent or -1, in the new order).
    struct GroupOrder
    {
      std::vector<int> order, inverse, parent;
    };

    /// AMD, then a postorder of its elimination tree, which keeps the fill
    /// and makes every supernode a range of consecutive columns.
    GroupOrder
    order_groups(const GroupGraph &groups)
    {
      const int        n_groups = groups.size();
      const int       *start    = groups.graph_start.data();
      const int       *graph    = groups.graph.data();
      const std::vector<int> amd = amd_order(n_groups, start, graph);
      std::vector<int>       amd_inverse(n_groups);
      for (int k = 0; k < n_groups; ++k)
        amd_inverse[amd[k]] = k;
      const std::vector<int> post =
        postorder(elimination_tree(n_groups, start, graph, amd, amd_inverse));
      GroupOrder result;
      result.order.resize(n_groups);
      result.inverse.resize(n_groups);
      for (int k = 0; k < n_groups; ++k)
        {
          result.order[k]                 = amd[post[k]];
          result.inverse[result.order[k]] = k;
        }
      result.parent = elimination_tree(n_groups, start, graph, result.order, result.inverse);
      return result;
    }


    /// The neighbour groups of the k-th group in the new order.
    std::pair<const int *, const int *>
    neighbours(const GroupGraph &groups, const GroupOrder &order, const int k)
    {
      return std::make_pair(groups.graph.data() + groups.graph_start[order.order[k]],
                            groups.graph.data() + groups.graph_start[order.order[k] + 1]);
    }


    /// Column counts of L, in unknowns: row k of L is the set of groups met
    /// when walking up the tree from each i < k with a(k,i) != 0, until k.
    std::vector<int>
    column_counts(const GroupGraph &groups, const GroupOrder &order)
    {
      const int        n_groups = groups.size();
      std::vector<int> count(n_groups), mark(n_groups, -1);
      for (int k = 0; k < n_groups; ++k)
        {
          const int width = groups.width(order.order[k]);
          count[k] += width;
          mark[k] = k;
          for (auto [e, end] = neighbours(groups, order, k); e != end; ++e)
            for (int j = order.inverse[*e]; j < k && mark[j] != k; j = order.parent[j])
              {
                mark[j] = k;
                count[j] += width;
              }
        }
      return count;
    }


    /// Supernodes, as the first group of each (and the number of groups):
    /// group j joins the supernode that ends with its child j-1 if that
    /// adds few explicit zeros (the stored height of its columns grows from
    /// count[j-1] to width(j-1) + count[j]); fundamental supernodes (no
    /// zeros) are the case relaxed_zeros = 0.
    std::vector<int>
    relaxed_supernodes(const GroupGraph       &groups,
                       const GroupOrder       &order,
                       const std::vector<int> &count,
                       const unsigned int      max_relaxed_columns,
                       const double            relaxed_zeros)
    {
      const int  n_groups = groups.size();
      const auto width    = [&](const int k) { return groups.width(order.order[k]); };
      std::vector<int> first_group(1, 0);
      std::size_t      columns = width(0), zeros = 0;
      std::size_t      entries = columns * count[0];
      for (int j = 1; j < n_groups; ++j)
        {
          const std::size_t growth      = width(j - 1) + count[j] - count[j - 1];
          const std::size_t new_zeros   = zeros + columns * growth;
          const std::size_t new_entries = entries + columns * growth +
                                          std::size_t(width(j)) * count[j];
          const std::size_t new_columns = columns + width(j);
          const bool        merge =
            order.parent[j - 1] == j &&
            (new_zeros == 0 ||
             (new_columns <= max_relaxed_columns &&
              double(new_zeros) <= relaxed_zeros * double(new_entries)));
          if (merge)
            {
              columns = new_columns;
              entries = new_entries;
              zeros   = new_zeros;
            }
          else
            {
              first_group.push_back(j);
              columns = width(j);
              entries = std::size_t(columns) * count[j];
              zeros   = 0;
            }
        }
      first_group.push_back(n_groups);
      return first_group;
    }


    /// Row groups of each supernode below its pivots (compressed, sorted):
    /// its own entries and its children's rows that lie below its last
    /// group; and the children of each supernode.
    struct RowsBelowPivots
    {
      std::vector<int>              start, groups;
      std::vector<std::vector<int>> children;
    };

    RowsBelowPivots
    rows_below_pivots(const GroupGraph       &graph,
                      const GroupOrder       &order,
                      const std::vector<int> &first_group)
    {
      const int        n_supernodes = first_group.size() - 1;
      std::vector<int> supernode_of(graph.size());
      for (int s = 0; s < n_supernodes; ++s)
        std::fill(supernode_of.begin() + first_group[s],
                  supernode_of.begin() + first_group[s + 1],
                  s);

      RowsBelowPivots   result;
      std::vector<int> &below = result.groups;
      result.start.assign(1, 0);
      result.children.resize(n_supernodes);
      std::vector<int> mark(graph.size(), -1);
      for (int s = 0; s < n_supernodes; ++s)
        {
          const int   last  = first_group[s + 1] - 1;
          std::size_t begin = below.size();
          const auto  add   = [&](const int i) {
            if (i > last && mark[i] != s)
              {
                mark[i] = s;
                below.push_back(i);
              }
          };
          for (int j = first_group[s]; j <= last; ++j)
            for (auto [e, end] = neighbours(graph, order, j); e != end; ++e)
              add(order.inverse[*e]);
          for (const int c : result.children[s])
            for (int e = result.start[c]; e < result.start[c + 1]; ++e)
              add(below[e]);
          std::sort(below.begin() + begin, below.end());
          result.start.push_back(below.size());
          if (below.size() > begin)
            result.children[supernode_of[below[begin]]].push_back(s);
        }
      return result;
    }


    /// The work of the busiest of `threads` threads if each takes the next
    /// of these subtrees, most work first.
    double
    busiest_thread_work(const std::vector<int>    &roots,
                        const std::vector<double> &subtree_work,
                        const unsigned int         threads)
    {
      std::vector<double> by_work;
      for (const int r : roots)
        by_work.push_back(subtree_work[r]);
      std::sort(by_work.begin(), by_work.end(), std::greater<>());
      std::vector<double> load(threads, 0.);
      for (const double w : by_work)
        *std::min_element(load.begin(), load.end()) += w;
      return *std::max_element(load.begin(), load.end());
    }


    /// Dense LDL^T of the m x ns panel of the front F, right-looking,
    /// column by column: L11, D and L21 in place, and W = L21 D (column k of
    /// the panel before its division by d_k) for the update F22 - L21 W^T.
    template <typename Number>
    void
    factorize_panel(MatrixMap<Number> &F, MatrixMap<Number> &W, const int ns)
    {
      const int m  = F.rows();
      const int nu = m - ns;
      for (int k = 0; k < ns; ++k)
        {
          const Number d = F(k, k);
          if (!(std::isfinite(d) && d != Number(0)))
            throw std::runtime_error("zero or non-finite pivot in the LDL^T factorisation");
          for (int j = k + 1; j < ns; ++j)
            {
              const Number l = F(j, k) / d;
              F.col(j).segment(j, m - j) -= l * F.col(k).segment(j, m - j);
            }
          if (nu > 0)
            W.col(k) = F.col(k).tail(nu);
          F.col(k).segment(k + 1, m - k - 1) /= d;
        }
    }


    /// F22 -= L21 W^T (lower triangle). Column by column (matrix-vector
    /// products), which takes fewer instructions than Eigen's triangular
    /// matrix product on most fronts, or as one blocked product (fronts
    /// with at least blocked_update_rows rows below the pivots).
    template <typename Number>
    void
    update_front(MatrixMap<Number>       &F,
                 const MatrixMap<Number> &W,
                 const int                ns,
                 const bool               blocked)
    {
      const int  nu  = F.rows() - ns;
      const auto L21 = F.bottomLeftCorner(nu, ns);
      auto       F22 = F.bottomRightCorner(nu, nu);
      if (blocked)
        F22.template triangularView<Eigen::Lower>() -= L21 * W.transpose();
      else
        for (int c = 0; c < nu; ++c)
          F22.col(c).tail(nu - c).noalias() -= L21.bottomRows(nu - c) * W.row(c).transpose();
    }
  } // namespace



  // The symbolic phase: the order and the supernodes on the graph of the
  // column groups, then everything in unknowns.
  std::size_t
  SupernodalStructure::analyze_structure(const int  n_rows,
                                         const int *row_start_in,
                                         const int *column)
  {
    n = n_rows;
    const GroupGraph       groups      = group_graph(n, row_start_in, column);
    const GroupOrder       order       = order_groups(groups);
    const std::vector<int> group_first = set_permutation(groups.group_start, order.order);
    const std::vector<int> first_group = relaxed_supernodes(
      groups, order, column_counts(groups, order), max_relaxed_columns, relaxed_zeros);
    const RowsBelowPivots below = rows_below_pivots(groups, order, first_group);

    const std::size_t largest_front =
      set_supernode_rows(group_first, first_group, below.start, below.groups);
    locate_front_entries(set_lower_triangle(row_start_in, column), below.children);
    set_children(below.children);
    schedule_threads(front_work());
    set_solve_schedule();
    return largest_front;
  }


  template <typename Number>
  void
  BasicSparseLDLT<Number>::analyze(const int n_rows, const int *row_start_in, const int *column)
  {
    const std::size_t largest_front = analyze_structure(n_rows, row_start_in, column);
    factor.resize(factor_start.back());
    kept_values.resize(kept_size);
    workspaces.resize(subtree_roots.empty() ? 1 : threads);
    for (Workspace &workspace : workspaces)
      {
        workspace.front.resize(largest_front * largest_front);
        workspace.block.resize(largest_front * largest_front);
        workspace.coefficients.resize(
          std::max(largest_front, ShortVectorKernels::workspace_floats(int(largest_front))));
      }
  }


  std::vector<int>
  SupernodalStructure::set_permutation(const std::vector<int> &group_start,
                                       const std::vector<int> &order)
  {
    const int        n_groups = order.size();
    std::vector<int> group_first(n_groups + 1, 0);
    for (int k = 0; k < n_groups; ++k)
      group_first[k + 1] = group_first[k] + (group_start[order[k] + 1] - group_start[order[k]]);
    permutation.resize(n);
    for (int k = 0; k < n_groups; ++k)
      for (int t = 0; t < group_first[k + 1] - group_first[k]; ++t)
        permutation[group_first[k] + t] = group_start[order[k]] + t;
    return group_first;
  }


  std::size_t
  SupernodalStructure::set_supernode_rows(const std::vector<int> &group_first,
                                          const std::vector<int> &first_group,
                                          const std::vector<int> &below_start,
                                          const std::vector<int> &below)
  {
    const int n_supernodes = first_group.size() - 1;
    first_column.resize(n_supernodes + 1);
    row_start.assign(1, 0);
    rows.clear();
    factor_start.assign(1, 0);
    std::size_t largest_front = 0;
    for (int s = 0; s <= n_supernodes; ++s)
      first_column[s] = group_first[first_group[s]];
    for (int s = 0; s < n_supernodes; ++s)
      {
        for (int j = first_column[s]; j < first_column[s + 1]; ++j)
          rows.push_back(j);
        for (int e = below_start[s]; e < below_start[s + 1]; ++e)
          for (int j = group_first[below[e]]; j < group_first[below[e] + 1]; ++j)
            rows.push_back(j);
        row_start.push_back(rows.size());
        const std::size_t m = front_size(s);
        factor_start.push_back(factor_start.back() + m * pivot_count(s));
        largest_front = std::max(largest_front, m);
      }
    return largest_front;
  }


  std::vector<int>
  SupernodalStructure::set_lower_triangle(const int *row_start_in, const int *column)
  {
    std::vector<int> unknown_inverse(n);
    for (int k = 0; k < n; ++k)
      unknown_inverse[permutation[k]] = k;
    lower_start.assign(n + 1, 0);
    std::vector<int> lower_row;
    lower_source.clear();
    for (int k = 0; k < n; ++k)
      {
        for (int e = row_start_in[permutation[k]]; e < row_start_in[permutation[k] + 1]; ++e)
          if (unknown_inverse[column[e]] >= k)
            {
              lower_row.push_back(unknown_inverse[column[e]]);
              lower_source.push_back(e);
            }
        lower_start[k + 1] = lower_row.size();
      }
    return lower_row;
  }


  void
  SupernodalStructure::locate_front_entries(const std::vector<int>              &lower_row,
                                            const std::vector<std::vector<int>> &child_lists)
  {
    const int        n_supernodes = first_column.size() - 1;
    std::vector<int> position_in_front(n);
    front_index.resize(lower_row.size());
    position_in_parent.assign(rows.size(), 0);
    for (int s = 0; s < n_supernodes; ++s)
      {
        const int m = front_size(s);
        for (int t = 0; t < m; ++t)
          position_in_front[rows[row_start[s] + t]] = t;
        for (int c = 0; c < pivot_count(s); ++c)
          for (int e = lower_start[first_column[s] + c]; e < lower_start[first_column[s] + c + 1];
               ++e)
            front_index[e] = c * m + position_in_front[lower_row[e]];
        for (const int child : child_lists[s])
          for (int e = row_start[child] + pivot_count(child); e < row_start[child + 1]; ++e)
            position_in_parent[e] = position_in_front[rows[e]];
      }
  }


  void
  SupernodalStructure::set_children(const std::vector<std::vector<int>> &child_lists)
  {
    children_start.assign(1, 0);
    children.clear();
    for (const std::vector<int> &list : child_lists)
      {
        children.insert(children.end(), list.begin(), list.end());
        children_start.push_back(children.size());
      }
  }


  // Work of a front: its pivot panel, its update matrix and the sums into
  // it, in multiply-adds.
  std::vector<double>
  SupernodalStructure::front_work() const
  {
    const int           n_supernodes = first_column.size() - 1;
    std::vector<double> work(n_supernodes);
    for (int s = 0; s < n_supernodes; ++s)
      {
        const double ns = pivot_count(s);
        const double m  = front_size(s);
        work[s]         = ns * (ns * m + (m - ns) * (m - ns)) / 2. + m * m / 2.;
      }
    return work;
  }



  // The subtrees that the threads share out, by a greedy search: start from
  // the roots, and replace the subtree with the most work by its children
  // (its root moves above the subtrees). Keep the set with the least
  // estimated time: the work above the subtrees plus that of the busiest
  // thread, if each thread takes the next subtree, most work first.
  void
  SupernodalStructure::schedule_threads(const std::vector<double> &work)
  {
    const int n_supernodes = work.size();
    subtree_roots.clear();
    top_supernodes.clear();
    role.assign(n_supernodes, Role::in_subtree);
    kept_start.assign(n_supernodes, 0);
    thread_speedup = 1.;
    if (threads < 2)
      return;

    std::vector<int>          parent;
    const std::vector<double> subtree_work = work_of_subtrees(work, parent);
    const double total_work = std::accumulate(work.begin(), work.end(), 0.);
    thread_speedup = total_work / choose_subtrees(work, subtree_work, parent, total_work);
    if (subtree_roots.empty() || thread_speedup < 1.05)
      {
        subtree_roots.clear();
        top_supernodes.clear();
        thread_speedup = 1.;
        return;
      }
    assign_roles(subtree_work);
  }


  // Supernodes are in postorder: a subtree is a range ending at its root.
  std::vector<double>
  SupernodalStructure::work_of_subtrees(const std::vector<double> &work, std::vector<int> &parent)
  {
    const int           n_supernodes = work.size();
    std::vector<double> subtree_work(work);
    parent.assign(n_supernodes, -1);
    subtree_first.resize(n_supernodes);
    for (int s = 0; s < n_supernodes; ++s)
      {
        subtree_first[s] = s;
        for (int k = children_start[s]; k < children_start[s + 1]; ++k)
          {
            const int c = children[k];
            parent[c]   = s;
            subtree_work[s] += subtree_work[c];
            subtree_first[s] = std::min(subtree_first[s], subtree_first[c]);
          }
      }
    return subtree_work;
  }


  // The greedy search; sets subtree_roots and top_supernodes, and returns
  // the estimated time of that schedule (the total work if no split is
  // faster).
  double
  SupernodalStructure::choose_subtrees(const std::vector<double> &work,
                                       const std::vector<double> &subtree_work,
                                       const std::vector<int>    &parent,
                                       const double               total_work)
  {
    std::vector<int> candidates, above;
    for (unsigned int s = 0; s < work.size(); ++s)
      if (parent[s] == -1)
        candidates.push_back(s);
    double above_work = 0.;
    double best_time  = total_work;
    for (;;)
      {
        const double time = busiest_thread_work(candidates, subtree_work, threads) + above_work;
        if (time < best_time)
          {
            best_time      = time;
            subtree_roots  = candidates;
            top_supernodes = above;
          }
        const auto largest =
          std::max_element(candidates.begin(), candidates.end(), [&](const int a, const int b) {
            return subtree_work[a] < subtree_work[b];
          });
        if (largest == candidates.end() || above_work + work[*largest] > best_time ||
            children_start[*largest] == children_start[*largest + 1])
          break;
        const int r = *largest;
        candidates.erase(largest);
        candidates.insert(candidates.end(),
                          children.begin() + children_start[r],
                          children.begin() + children_start[r + 1]);
        above.push_back(r);
        above_work += work[r];
      }
    return best_time;
  }


  // The chosen subtrees, most work first, their roots and the supernodes
  // above them; and the storage of the updates those two kinds keep.
  void
  SupernodalStructure::assign_roles(const std::vector<double> &subtree_work)
  {
    std::sort(subtree_roots.begin(), subtree_roots.end(), [&](const int a, const int b) {
      return subtree_work[a] > subtree_work[b];
    });
    std::sort(top_supernodes.begin(), top_supernodes.end());
    for (const int r : subtree_roots)
      role[r] = Role::subtree_root;
    for (const int s : top_supernodes)
      role[s] = Role::above_subtrees;
    // One array for all kept updates, which keeps its memory from one
    // pattern to the next.
    std::size_t size = 0;
    for (unsigned int s = 0; s < role.size(); ++s)
      if (role[s] != Role::in_subtree)
        {
          kept_start[s] = size;
          size += std::size_t(update_size(s)) * update_size(s);
        }
    kept_size = size;
  }



  // For the parallel forward solve: the rows of each supernode in a subtree
  // that lie above its subtree (a suffix of its sorted rows), and where its
  // update of them is kept.
  void
  SupernodalStructure::set_solve_schedule()
  {
    const int n_supernodes = first_column.size() - 1;
    solve_kept_start.assign(n_supernodes + 1, 0);
    for (const int root : subtree_roots)
      for (int s = subtree_first[root]; s <= root; ++s)
        {
          const int *begin = rows.data() + row_start[s] + pivot_count(s);
          const int *end   = rows.data() + row_start[s + 1];
          solve_kept_start[s + 1] = end - std::lower_bound(begin, end, first_column[root + 1]);
        }
    for (int s = 0; s < n_supernodes; ++s)
      solve_kept_start[s + 1] += solve_kept_start[s];
  }



  template <typename Number>
  void
  BasicSparseLDLT<Number>::factorize(const double *value)
  {
    const int n_supernodes = first_column.size() - 1;
    for (Workspace &workspace : workspaces)
      workspace.value_top = 0;
    if (subtree_roots.empty())
      {
        for (int s = 0; s < n_supernodes; ++s)
          factorize_supernode(s, value, workspaces[0]);
        return;
      }

    // Each thread takes the next subtree, those with the most work first.
    std::atomic<std::size_t> next_subtree{0};
    const auto factorize_subtrees = [&](const unsigned int t) {
      try
        {
          for (std::size_t k; (k = next_subtree++) < subtree_roots.size();)
            for (int s = subtree_first[subtree_roots[k]]; s <= subtree_roots[k]; ++s)
              factorize_supernode(s, value, workspaces[t]);
        }
      catch (...)
        {
          next_subtree = subtree_roots.size(); // the others stop too
          throw;
        }
    };
    // On the program's pool, which rethrows the failure of the lowest
    // thread; in a smaller pool the caller takes the subtrees left over.
    worker_pool().run(workspaces.size(), factorize_subtrees);
    for (const int s : top_supernodes)
      factorize_supernode(s, value, workspaces[0]);
  }



  template <typename Number>
  void
  BasicSparseLDLT<Number>::factorize_supernode(const int     s,
                                               const double *value,
                                               Workspace    &workspace)
  {
    const int ns = pivot_count(s);
    const int m  = front_size(s);
    const int nu = update_size(s);

    assemble_front(s, value, workspace);
    MatrixMap<Number> F(workspace.front.data(), m, m, Eigen::OuterStride<>(m));
    MatrixMap<Number> W(workspace.block.data(), nu, ns, Eigen::OuterStride<>(std::max(nu, 1)));
    if constexpr (std::is_same_v<Number, float>)
      {
        if (uses_wide_kernels())
          WideKernels::factorize_front(F.data(), m, ns, W.data(), workspace.coefficients.data());
        else if (uses_short_vector_kernels())
          ShortVectorKernels::factorize_front(F.data(), m, ns, W.data(), workspace.coefficients.data());
      }
    if (!uses_vector_kernels())
      {
        factorize_panel(F, W, ns);
        if (nu > 0)
          update_front(F, W, ns, nu >= blocked_update_rows);
      }
    if (nu > 0)
      keep_update(s, workspace);
    // The pivot columns are contiguous in both: one copy.
    std::copy_n(F.data(), std::size_t(m) * ns, factor.data() + factor_start[s]);
  }


  // The front: this supernode's columns of A plus its children's updates,
  // the last child's first (as they come off the stack).
  template <typename Number>
  void
  BasicSparseLDLT<Number>::assemble_front(const int s, const double *value, Workspace &workspace)
  {
    std::vector<Number> &front = workspace.front;
    const int            first = first_column[s];
    const int            ns    = pivot_count(s);
    const int            m     = front_size(s);
    const int            nu    = update_size(s);

    MatrixMap<Number> F(front.data(), m, m, Eigen::OuterStride<>(m));
    for (int c = 0; c < ns; ++c)
      F.col(c).tail(m - c).setZero();
    F.bottomRightCorner(nu, nu).template triangularView<Eigen::Lower>().setZero();
    for (int e = lower_start[first]; e < lower_start[first + ns]; ++e)
      front[front_index[e]] += Number(value[lower_source[e]]);
    for (int k = children_start[s + 1] - 1; k >= children_start[s]; --k)
      {
        const int     c    = children[k];
        const int     size = update_size(c);
        const Number *U;
        if (role[c] != Role::in_subtree)
          U = kept_values.data() + kept_start[c];
        else
          {
            workspace.value_top -= std::size_t(size) * size;
            U = workspace.update_values.data() + workspace.value_top;
          }
        const int *position = position_in_parent.data() + row_start[c + 1] - size;
        for (int a = 0; a < size; ++a)
          {
            Number *column = front.data() + std::size_t(position[a]) * m;
            for (int b = a; b < size; ++b)
              column[position[b]] += U[a * size + b];
          }
      }
  }


  // The update matrix of supernode s (the lower triangle of the front's
  // F22, by columns): on its thread's stack, or in kept_values.
  template <typename Number>
  void
  BasicSparseLDLT<Number>::keep_update(const int s, Workspace &workspace)
  {
    const int ns = pivot_count(s);
    const int m  = front_size(s);
    const int nu = update_size(s);

    Number *U;
    if (role[s] != Role::in_subtree)
      U = kept_values.data() + kept_start[s];
    else
      {
        std::vector<Number> &update_values = workspace.update_values;
        std::size_t         &value_top     = workspace.value_top;
        if (update_values.size() < value_top + std::size_t(nu) * nu)
          update_values.resize(2 * (value_top + std::size_t(nu) * nu));
        U = update_values.data() + value_top;
        value_top += std::size_t(nu) * nu;
      }
    const MatrixMap<Number> F(workspace.front.data(), m, m, Eigen::OuterStride<>(m));
    for (int a = 0; a < nu; ++a)
      std::copy(&F(ns + a, ns + a), &F(ns + a, ns + a) + (nu - a), U + a * nu + a);
  }



  // The triangular solves, supernode by supernode: L D z = b forwards,
  // then L^T x = z backwards. With subtrees (threads > 1 and a large
  // factor), the threads take the subtrees, and each sum is formed in the
  // same order as on one thread, so x is the same to the bit:
  // - forwards, a subtree's supernodes update the rows of its own
  //   supernodes at once, and keep their updates of the rows above the
  //   subtrees; one thread then walks all supernodes in order, adding the
  //   kept updates and solving with the supernodes above the subtrees;
  // - backwards, one thread solves with the supernodes above the subtrees,
  //   then the threads take the subtrees (each supernode reads only the
  //   rows of its ancestors).
  template <typename Number>
  void
  BasicSparseLDLT<Number>::solve(const double *b, double *x) const
  {
    const int                                n_supernodes = first_column.size() - 1;
    Eigen::Matrix<Number, Eigen::Dynamic, 1> y(n), gathered;
    for (int k = 0; k < n; ++k)
      y[k] = Number(b[permutation[k]]);

    if (solves_in_parallel())
      solve_in_parallel(y);
    else
      {
        for (int s = 0; s < n_supernodes; ++s)
          {
            forward_supernode(s, y, gathered);
            add_update(s, gathered.data(), pivot_count(s), front_size(s), y);
          }
        for (int s = n_supernodes - 1; s >= 0; --s)
          backward_supernode(s, y, gathered);
      }
    for (int k = 0; k < n; ++k)
      x[permutation[k]] = y[k];
  }


  template <typename Number>
  template <typename Vector>
  void
  BasicSparseLDLT<Number>::solve_in_parallel(Vector &y) const
  {
    const int           n_supernodes = first_column.size() - 1;
    std::vector<Vector> gathered(workspaces.size());
    Vector              kept_updates(solve_kept_start.back());

    // Forwards: the subtrees, then everything in order on one thread.
    std::atomic<std::size_t> next_subtree{0};
    worker_pool().run(workspaces.size(), [&](const unsigned int t) {
      for (std::size_t k; (k = next_subtree++) < subtree_roots.size();)
        {
          const int root = subtree_roots[k];
          for (int s = subtree_first[root]; s <= root; ++s)
            {
              forward_supernode(s, y, gathered[t]);
              const int ns = pivot_count(s), kept = solve_kept_rows(s);
              const int above = front_size(s) - kept; // the rows from here on
              add_update(s, gathered[t].data(), ns, above, y);
              std::copy_n(gathered[t].data() + above - ns,
                          kept,
                          kept_updates.data() + solve_kept_start[s]);
            }
        }
    });
    for (int s = 0; s < n_supernodes; ++s)
      if (role[s] == Role::above_subtrees)
        {
          forward_supernode(s, y, gathered[0]);
          add_update(s, gathered[0].data(), pivot_count(s), front_size(s), y);
        }
      else if (solve_kept_rows(s) > 0)
        add_update(s,
                   kept_updates.data() + solve_kept_start[s],
                   front_size(s) - solve_kept_rows(s),
                   front_size(s),
                   y);

    // Backwards: above the subtrees on one thread, then the subtrees.
    for (auto s = top_supernodes.rbegin(); s != top_supernodes.rend(); ++s)
      backward_supernode(*s, y, gathered[0]);
    next_subtree = 0;
    worker_pool().run(workspaces.size(), [&](const unsigned int t) {
      for (std::size_t k; (k = next_subtree++) < subtree_roots.size();)
        {
          const int root = subtree_roots[k];
          for (int s = root; s >= subtree_first[root]; --s)
            backward_supernode(s, y, gathered[t]);
        }
    });
  }


  // Forwards at supernode s: its entries of y become those of
  // z = (L D)^-1 b, and `gathered` holds its update of the rows below its
  // pivots (add_update() adds it).
  template <typename Number>
  template <typename Vector>
  void
  BasicSparseLDLT<Number>::forward_supernode(const int s, Vector &y, Vector &gathered) const
  {
    using Matrix   = Eigen::Matrix<Number, Eigen::Dynamic, Eigen::Dynamic>;
    const int first = first_column[s], ns = pivot_count(s);
    const int m     = front_size(s);
    const Eigen::Map<const Matrix> L(factor.data() + factor_start[s], m, ns);
    auto                           ys = y.segment(first, ns);
    L.topRows(ns).template triangularView<Eigen::UnitLower>().solveInPlace(ys);
    update_below_pivots(L, ys, gathered);
    for (int c = 0; c < ns; ++c) // D, while L is in the cache
      ys[c] /= L(c, c);
  }


  // y at the rows t of supernode s, ns <= begin <= t < end, takes the
  // update in `values` (entry t - begin).
  template <typename Number>
  template <typename Vector>
  void
  BasicSparseLDLT<Number>::add_update(const int     s,
                                      const Number *values,
                                      const int     begin,
                                      const int     end,
                                      Vector       &y) const
  {
    const int *row = rows.data() + row_start[s];
    // The vector kernels give -L21 x, Eigen's loops L21 x.
    if (uses_vector_kernels())
      for (int t = begin; t < end; ++t)
        y[row[t]] += values[t - begin];
    else
      for (int t = begin; t < end; ++t)
        y[row[t]] -= values[t - begin];
  }


  // Backwards at supernode s: x_s = L11^-T (z_s - L21^T x_below).
  template <typename Number>
  template <typename Vector>
  void
  BasicSparseLDLT<Number>::backward_supernode(const int s, Vector &y, Vector &gathered) const
  {
    using Matrix    = Eigen::Matrix<Number, Eigen::Dynamic, Eigen::Dynamic>;
    const int  first = first_column[s], ns = pivot_count(s);
    const int  m   = front_size(s);
    const int *row = rows.data() + row_start[s];
    const Eigen::Map<const Matrix> L(factor.data() + factor_start[s], m, ns);
    gathered.resize(m - ns);
    for (int t = ns; t < m; ++t)
      gathered[t - ns] = y[row[t]];
    auto ys = y.segment(first, ns);
    subtract_transposed_below_pivots(L, gathered, ys);
    L.topRows(ns).template triangularView<Eigen::UnitLower>().transpose().solveInPlace(ys);
  }



  // gathered = L21 x (Eigen's loops) or -L21 x (the vector kernels), for
  // the rows of a supernode's factor L (m x ns) below its pivots.
  template <typename Number>
  template <typename FactorBlock, typename Segment, typename Vector>
  void
  BasicSparseLDLT<Number>::update_below_pivots(const FactorBlock &L,
                                               const Segment     &x,
                                               Vector            &gathered) const
  {
    const int m = L.rows(), ns = L.cols();
    if constexpr (std::is_same_v<Number, float>)
      if (uses_vector_kernels())
        {
          gathered.setZero(m - ns);
          if (uses_wide_kernels())
            WideKernels::subtract_columns(gathered.data(), L.data() + ns, m, m - ns, x.data(), ns);
          else
            ShortVectorKernels::subtract_columns(
              gathered.data(), L.data() + ns, m, m - ns, x.data(), ns);
          return;
        }
    gathered.noalias() = L.bottomRows(m - ns) * x;
  }


  // x -= L21^T g.
  template <typename Number>
  template <typename FactorBlock, typename Vector, typename Segment>
  void
  BasicSparseLDLT<Number>::subtract_transposed_below_pivots(const FactorBlock &L,
                                                            const Vector      &g,
                                                            Segment          &&x) const
  {
    const int m = L.rows(), ns = L.cols();
    if constexpr (std::is_same_v<Number, float>)
      if (uses_vector_kernels())
        {
          const auto dot = uses_wide_kernels() ? WideKernels::dot : ShortVectorKernels::dot;
          for (int k = 0; k < ns; ++k)
            x[k] -= dot(L.data() + std::size_t(k) * m + ns, g.data(), m - ns);
          return;
        }
    x.noalias() -= L.bottomRows(m - ns).transpose() * g;
  }



  std::size_t
  SupernodalStructure::factor_entries() const
  {
    std::size_t entries = 0;
    for (std::size_t s = 0; s + 1 < first_column.size(); ++s)
      {
        const std::size_t ns = pivot_count(s);
        const std::size_t m  = front_size(s);
        entries += ns * (ns + 1) / 2 + (m - ns) * ns;
      }
    return entries;
  }


  template class BasicSparseLDLT<double>;
  template class BasicSparseLDLT<float>;
} // namespace PFEM
