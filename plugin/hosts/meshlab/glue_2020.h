// SPDX-License-Identifier: GPL-3.0-or-later
// Debian's MeshLab 2020.09 (GUI, meshlabserver): MeshFilterInterface, errors in errorMessage.
#pragma once

#include <common/interfaces.h>

class SymfilterPlugin : public QObject, public MeshFilterInterface
{
    Q_OBJECT
    MESHLAB_PLUGIN_IID_EXPORTER(MESH_FILTER_INTERFACE_IID)
    Q_INTERFACES(MeshFilterInterface)

public:
    SymfilterPlugin();
    QString pluginName() const override;
    QString filterName(FilterIDType filter) const override;
    QString filterInfo(FilterIDType filter) const override;
    FilterClass getClass(QAction* a) override;
    FILTER_ARITY filterArity(QAction*) const override { return SINGLE_MESH; }
    int getPreConditions(QAction*) const override { return MeshModel::MM_NONE; }
    int postCondition(QAction*) const override { return MeshModel::MM_NONE; }
    void initParameterSet(QAction* a, MeshModel& m, RichParameterList& par) override;
    bool applyFilter(QAction* a, MeshDocument& md, const RichParameterList& par, vcg::CallBackPos* cb) override;
};
