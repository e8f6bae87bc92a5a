// SPDX-License-Identifier: GPL-3.0-or-later
// MeshLab 2025.07 (pymeshlab 2025.7): FilterPlugin, errors thrown as MLException.
#pragma once

#include <common/plugins/interfaces/filter_plugin.h>

class SymfilterPlugin : public QObject, public FilterPlugin
{
    Q_OBJECT
    MESHLAB_PLUGIN_IID_EXPORTER(FILTER_PLUGIN_IID)
    Q_INTERFACES(FilterPlugin)

public:
    SymfilterPlugin();
    QString pluginName() const override;
    QString vendor() const override;
    QString filterName(ActionIDType filter) const override;
    QString pythonFilterName(ActionIDType filter) const override;
    QString filterInfo(ActionIDType filter) const override;
    FilterClass getClass(const QAction* a) const override;
    FilterArity filterArity(const QAction*) const override { return SINGLE_MESH; }
    int getPreConditions(const QAction*) const override { return MeshModel::MM_NONE; }
    int postCondition(const QAction*) const override { return MeshModel::MM_NONE; }
    RichParameterList initParameterList(const QAction* a, const MeshModel& m) override;
    std::map<std::string, QVariant> applyFilter(const QAction* a, const RichParameterList& par, MeshDocument& md,
                                                unsigned int& postConditionMask, vcg::CallBackPos* cb) override;
};
