// SPDX-License-Identifier: GPL-3.0-or-later
#include "glue_2025.h"
#include "symfilter_common.h"
#include "symfilter_params.h"

using namespace symfilter;

SymfilterPlugin::SymfilterPlugin()
{
    for (int i = 0; i < filterCount(); ++i) typeList.push_back(i);
    for (ActionIDType id : types()) actionList.push_back(new QAction(filterName(id), this));
}

QString SymfilterPlugin::pluginName() const { return "FilterSymfilter"; }
QString SymfilterPlugin::vendor() const { return "symfilter"; }
QString SymfilterPlugin::filterName(ActionIDType f) const { return filters()[f].label; }
QString SymfilterPlugin::pythonFilterName(ActionIDType f) const { return filters()[f].python_name; }
QString SymfilterPlugin::filterInfo(ActionIDType f) const { return filters()[f].info; }

FilterPlugin::FilterClass SymfilterPlugin::getClass(const QAction* a) const
{
    return FilterClass(filters()[ID(a)].meshlab_class);
}

RichParameterList SymfilterPlugin::initParameterList(const QAction* a, const MeshModel&)
{
    RichParameterList list;
    addParams<double>(list, filters()[ID(a)]);
    return list;
}

std::map<std::string, QVariant> SymfilterPlugin::applyFilter(const QAction* a, const RichParameterList& par,
                                                             MeshDocument& md, unsigned int& postConditionMask,
                                                             vcg::CallBackPos*)
{
    const SfFilter& f = filters()[ID(a)];
    Outcome out = run(f, paramArgs(par, f), md);
    for (const QString& line : out.log) log("%s", qUtf8Printable(line));
    if (!out.ok) {
        log(GLLogStream::WARNING, "%s", qUtf8Printable(out.error));
        throw MLException(out.error);
    }
    postConditionMask = MeshModel::MM_NONE;
    return {};
}
