#include <deal.II/base/utilities.h>

#include <deal.II/lac/solver_control.h>
#include <deal.II/lac/solver_gmres.h>

#include <pfem/block_amg_solver.h>

#include <Epetra_CrsMatrix.h>
#include <Epetra_Map.h>

#include <algorithm>
#include <cmath>

namespace PFEM
{
  namespace
  {
    /// The n x n system in compressed rows as a matrix for FGMRES.
    struct CompressedRowMatrix
    {
      const int    *row_start;
      const int    *column;
      const double *value;

      void
      vmult(Vector<double> &y, const Vector<double> &x) const
      {
        for (unsigned int row = 0; row < y.size(); ++row)
          {
            double sum = 0.;
            for (int k = row_start[row]; k < row_start[row + 1]; ++k)
              sum += value[k] * x[column[k]];
            y[row] = sum;
          }
      }
    };
  } // namespace



  BlockAMGSolver::BlockAMGSolver() = default;

  BlockAMGSolver::~BlockAMGSolver() = default;



  void
  BlockAMGSolver::set_blocks(const std::vector<bool> &is_velocity_dof,
                             const unsigned int       velocity_components)
  {
    is_velocity = is_velocity_dof;
    velocity_dofs.clear();
    pressure_dofs.clear();
    block_index.resize(is_velocity.size());
    for (unsigned int i = 0; i < is_velocity.size(); ++i)
      {
        auto &block = is_velocity[i] ? velocity_dofs : pressure_dofs;
        block_index[i] = block.size();
        block.push_back(i);
      }
    velocity_residual.reinit(velocity_dofs.size());
    velocity_correction.reinit(velocity_dofs.size());
    pressure_residual.reinit(pressure_dofs.size());
    pressure_correction.reinit(pressure_dofs.size());
    patterns_ready = false;

    // The velocity block couples the components of a node: aggregate them
    // together, with one constant mode per component.
    velocity_amg_data                       = {};
    velocity_amg_data.elliptic              = true;
    velocity_amg_data.higher_order_elements = false;
    velocity_amg_data.constant_modes.assign(velocity_components,
                                            std::vector<bool>(velocity_dofs.size(), false));
    for (unsigned int i = 0; i < velocity_dofs.size(); ++i)
      velocity_amg_data.constant_modes[i % velocity_components][i] = true;
  }



  void
  BlockAMGSolver::Block::make_epetra_matrix()
  {
    const int        n = row_start.size() - 1;
    const Epetra_Map map(n, 0, Utilities::Trilinos::comm_self());
    std::vector<int> entries(n);
    for (int i = 0; i < n; ++i)
      entries[i] = row_start[i + 1] - row_start[i];
    matrix = std::make_unique<Epetra_CrsMatrix>(Copy, map, entries.data(), true);
    value.assign(column.size(), 0.);
    for (int i = 0; i < n; ++i)
      matrix->InsertGlobalValues(i, entries[i], &value[row_start[i]], &column[row_start[i]]);
    matrix->FillComplete();

    // FillComplete() may reorder a row's entries: find each one again.
    epetra_value.assign(column.size(), nullptr);
    for (int i = 0; i < n; ++i)
      {
        int     count;
        double *values;
        int    *local_columns;
        matrix->ExtractMyRowView(i, count, values, local_columns);
        for (int e = 0; e < count; ++e)
          {
            const int  j     = matrix->ColMap().GID(local_columns[e]);
            const auto begin = column.begin() + row_start[i], end = column.begin() + row_start[i + 1];
            epetra_value[std::find(begin, end, j) - column.begin()] = values + e;
          }
      }
  }



  void
  BlockAMGSolver::Block::copy_values()
  {
    for (std::size_t k = 0; k < value.size(); ++k)
      *epetra_value[k] = value[k];
  }



  void
  BlockAMGSolver::make_block_patterns(const int *row_start, const int *column)
  {
    Block &a = velocity_block;
    a.row_start.assign(1, 0);
    a.column.clear();
    velocity_block_position.assign(row_start[is_velocity.size()], -1);
    for (const int row : velocity_dofs)
      {
        for (int k = row_start[row]; k < row_start[row + 1]; ++k)
          if (is_velocity[column[k]])
            {
              velocity_block_position[k] = a.column.size();
              a.column.push_back(block_index[column[k]]);
            }
        a.row_start.push_back(a.column.size());
      }
    a.make_epetra_matrix();

    // -S couples a pressure with those of P's row and with those of the G
    // rows of the velocities in its D row.
    Block &s = negative_schur_complement;
    s.row_start.assign(1, 0);
    s.column.clear();
    pressure_sign.resize(pressure_dofs.size());
    std::vector<bool> is_listed(pressure_dofs.size(), false);
    std::vector<int>  row_columns;
    const auto        list = [&](const int j) {
      if (!is_velocity[j] && !is_listed[block_index[j]])
        {
          is_listed[block_index[j]] = true;
          row_columns.push_back(block_index[j]);
        }
    };
    for (unsigned int i = 0; i < pressure_dofs.size(); ++i)
      {
        const int row    = pressure_dofs[i];
        pressure_sign[i] = row_start[row + 1] - row_start[row] == 1 ? 1. : -1.;
        for (int k = row_start[row]; k < row_start[row + 1]; ++k)
          if (!is_velocity[column[k]])
            list(column[k]);
          else
            for (int m = row_start[column[k]]; m < row_start[column[k] + 1]; ++m)
              list(column[m]);
        std::sort(row_columns.begin(), row_columns.end());
        for (const int j : row_columns)
          is_listed[j] = false;
        s.column.insert(s.column.end(), row_columns.begin(), row_columns.end());
        s.row_start.push_back(s.column.size());
        row_columns.clear();
      }
    s.make_epetra_matrix();
  }



  void
  BlockAMGSolver::compute_block_values(const int *row_start, const int *column, const double *value)
  {
    Block &a = velocity_block;
    std::vector<double> diagonal(velocity_dofs.size(), 0.);
    for (unsigned int i = 0; i < velocity_dofs.size(); ++i)
      {
        const int row = velocity_dofs[i];
        for (int k = row_start[row]; k < row_start[row + 1]; ++k)
          if (velocity_block_position[k] >= 0)
            {
              a.value[velocity_block_position[k]] = value[k];
              if (column[k] == row)
                diagonal[i] = value[k];
            }
      }
    a.copy_values();

    // -S = -P + D diag(A)^-1 G, row by row: `position` finds a column in
    // the row's values.
    Block           &s = negative_schur_complement;
    std::vector<int> position(pressure_dofs.size(), -1);
    for (unsigned int i = 0; i < pressure_dofs.size(); ++i)
      {
        for (int e = s.row_start[i]; e < s.row_start[i + 1]; ++e)
          {
            position[s.column[e]] = e;
            s.value[e]            = 0.;
          }
        // A constrained pressure keeps its sign, so that -S stays
        // positive definite.
        const int  row         = pressure_dofs[i];
        const bool constrained = pressure_sign[i] > 0.;
        for (int k = row_start[row]; k < row_start[row + 1]; ++k)
          {
            const int j = column[k];
            if (!is_velocity[j])
              s.value[position[block_index[j]]] -= constrained ? -value[k] : value[k];
            else if (const double d = diagonal[block_index[j]]; d != 0.)
              for (int m = row_start[j]; m < row_start[j + 1]; ++m)
                if (!is_velocity[column[m]])
                  s.value[position[block_index[column[m]]]] += value[k] * value[m] / d;
          }
      }
    s.copy_values();
  }



  unsigned int
  BlockAMGSolver::solve(const int      *row_start,
                        const int      *column,
                        const double   *value,
                        const double   *rhs,
                        double         *x,
                        const Settings &settings)
  {
    system_row_start    = row_start;
    system_column       = column;
    system_value        = value;
    if (!patterns_ready)
      make_block_patterns(row_start, column);
    patterns_ready = true;
    compute_block_values(row_start, column, value);

    velocity_amg.initialize(*velocity_block.matrix, velocity_amg_data);

    TrilinosWrappers::PreconditionAMG::AdditionalData schur_data;
    schur_data.elliptic              = true;
    schur_data.higher_order_elements = false;
    schur_amg.initialize(*negative_schur_complement.matrix, schur_data);

    const unsigned int   n = is_velocity.size();
    Vector<double>       b(rhs, rhs + n), solution(x, x + n), residual(n);
    CompressedRowMatrix  matrix{row_start, column, value};
    matrix.vmult(residual, solution);
    residual.sadd(-1., 1., b);
    const double target = std::max(settings.relative_tolerance * b.l2_norm(),
                                   settings.reduction * residual.l2_norm());

    SolverControl control(settings.max_iterations, target, false, false);
    SolverFGMRES<Vector<double>> fgmres(control,
                                        SolverFGMRES<Vector<double>>::AdditionalData(50));
    fgmres.solve(matrix, solution, b, *this);
    std::copy(solution.begin(), solution.end(), x);
    return control.last_step();
  }



  void
  BlockAMGSolver::vmult(Vector<double> &z, const Vector<double> &r) const
  {
    // z_p = S^-1 r_p, then z_u = A^-1 (r_u - G z_p).
    for (unsigned int i = 0; i < pressure_dofs.size(); ++i)
      pressure_residual[i] = r[pressure_dofs[i]];
    schur_amg.vmult(pressure_correction, pressure_residual);
    for (unsigned int i = 0; i < pressure_dofs.size(); ++i)
      pressure_correction[i] *= pressure_sign[i];

    for (unsigned int i = 0; i < velocity_dofs.size(); ++i)
      {
        const int row = velocity_dofs[i];
        double    g_z = 0.;
        for (int k = system_row_start[row]; k < system_row_start[row + 1]; ++k)
          if (!is_velocity[system_column[k]])
            g_z += system_value[k] * pressure_correction[block_index[system_column[k]]];
        velocity_residual[i] = r[row] - g_z;
      }
    velocity_amg.vmult(velocity_correction, velocity_residual);

    for (unsigned int i = 0; i < velocity_dofs.size(); ++i)
      z[velocity_dofs[i]] = velocity_correction[i];
    for (unsigned int i = 0; i < pressure_dofs.size(); ++i)
      z[pressure_dofs[i]] = pressure_correction[i];
  }
} // namespace PFEM
